//! Where each field of a RON document is: a light scanner that maps field paths such as
//! `robots[0].sensors.camera.fov_deg` to line:column and back.
//!
//! serde forgets positions once a value is deserialized, but a validation error must still
//! name the line and column of the offending field. This scanner walks the RON text once,
//! following its nesting (structs, tuples, lists, maps, enum variants, `Some(..)`), and
//! records the span of every field and element. It does not validate: ron's own parser has
//! already accepted (or rejected, with a position) the same text.
//!
//! Enum variants and `Some(..)` add no path segment: `kind: DiffDrive(wheel_radius_m: 0.1)`
//! gives the path `kind.wheel_radius_m`.

/// A 1-based line and column (characters), as ron reports them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct Position {
    /// Line, from 1.
    pub line: usize,
    /// Column, from 1.
    pub col: usize,
}

/// One field or element: its path and the span from its name (or first character) to the
/// end of its value.
#[derive(Clone, Debug, PartialEq)]
struct Entry {
    path: String,
    start: Position,
    end: Position,
}

/// The located fields of one document.
#[derive(Clone, Debug, Default)]
pub struct Locations {
    entries: Vec<Entry>,
    /// Every scalar that reads as a number (`1.5`, `-3`, `NaN`, `inf`): path and token.
    numbers: Vec<(String, String)>,
    /// Where the document's value starts.
    root: Option<Position>,
    /// Where the nesting first went deeper than [`MAX_NESTING`] (the scan stopped there).
    too_deep: Option<Position>,
}

/// The deepest nesting of `(`, `[` and `{` a scenario may have. The shipped scenes nest
/// at most 9 deep; the bound keeps the recursive parsers' stacks small, whatever the input.
pub const MAX_NESTING: usize = 64;

impl Locations {
    /// Scans a RON document.
    pub fn scan(src: &str) -> Self {
        let mut scanner = Scanner {
            chars: src.chars().collect(),
            i: 0,
            pos: Position { line: 1, col: 1 },
            out: Vec::new(),
            numbers: Vec::new(),
            depth: 0,
            too_deep: None,
        };
        scanner.skip_trivia();
        let root = scanner.peek().map(|_| scanner.pos);
        scanner.value("");
        Self {
            entries: scanner.out,
            numbers: scanner.numbers,
            root,
            too_deep: scanner.too_deep,
        }
    }

    /// Where the document first nests deeper than [`MAX_NESTING`], if it does; the
    /// fields after that point are not located.
    pub fn too_deep(&self) -> Option<Position> {
        self.too_deep
    }

    /// Every numeric scalar in the document, with its field path, in document order.
    pub fn numbers(&self) -> impl Iterator<Item = (String, &str)> {
        self.numbers.iter().map(|(p, t)| (p.clone(), t.as_str()))
    }

    /// Where `path` starts; for a path that is not written in the file (a defaulted field)
    /// the position of its nearest written ancestor, or of the document itself.
    pub fn find(&self, path: &str) -> Option<Position> {
        let mut p = path;
        loop {
            if let Some(e) = self.entries.iter().find(|e| e.path == p) {
                return Some(e.start);
            }
            let Some(cut) = p.rfind(['.', '[']) else {
                return self.root;
            };
            p = &p[..cut];
        }
    }

    /// The innermost field whose span holds `pos`.
    pub fn path_at(&self, pos: Position) -> Option<&str> {
        self.entries
            .iter()
            .filter(|e| e.start <= pos && pos <= e.end)
            .max_by_key(|e| (e.start, std::cmp::Reverse(e.end)))
            .map(|e| e.path.as_str())
    }
}

struct Scanner {
    chars: Vec<char>,
    i: usize,
    pos: Position,
    out: Vec<Entry>,
    numbers: Vec<(String, String)>,
    depth: usize,
    too_deep: Option<Position>,
}

impl Scanner {
    /// Enters a bracket; past [`MAX_NESTING`] records where and ends the scan.
    fn enter(&mut self) -> bool {
        self.depth += 1;
        if self.depth > MAX_NESTING {
            self.too_deep = Some(self.pos);
            self.i = self.chars.len();
            return false;
        }
        true
    }

    fn peek(&self) -> Option<char> {
        self.chars.get(self.i).copied()
    }

    fn peek_at(&self, k: usize) -> Option<char> {
        self.chars.get(self.i + k).copied()
    }

    fn bump(&mut self) -> Option<char> {
        let c = self.peek()?;
        self.i += 1;
        if c == '\n' {
            self.pos.line += 1;
            self.pos.col = 1;
        } else {
            self.pos.col += 1;
        }
        Some(c)
    }

    fn skip_trivia(&mut self) {
        loop {
            match (self.peek(), self.peek_at(1)) {
                (Some(c), _) if c.is_whitespace() => {
                    self.bump();
                }
                (Some('/'), Some('/')) => {
                    while self.peek().is_some_and(|c| c != '\n') {
                        self.bump();
                    }
                }
                (Some('/'), Some('*')) => {
                    self.bump();
                    self.bump();
                    let mut depth = 1;
                    while depth > 0 && self.peek().is_some() {
                        match (self.peek(), self.peek_at(1)) {
                            (Some('*'), Some('/')) => {
                                depth -= 1;
                                self.bump();
                            }
                            (Some('/'), Some('*')) => {
                                depth += 1;
                                self.bump();
                            }
                            _ => {}
                        }
                        self.bump();
                    }
                }
                _ => return,
            }
        }
    }

    fn ident(&mut self) -> String {
        let mut s = String::new();
        while let Some(c) = self.peek().filter(|c| c.is_alphanumeric() || *c == '_') {
            s.push(c);
            self.bump();
        }
        s
    }

    /// Whether an identifier followed by a single ':' starts here (a struct field).
    fn at_field_name(&self) -> Option<usize> {
        let first = self.peek()?;
        if !(first.is_alphabetic() || first == '_') {
            return None;
        }
        let mut k = 0;
        while self
            .peek_at(k)
            .is_some_and(|c| c.is_alphanumeric() || c == '_')
        {
            k += 1;
        }
        let mut j = k;
        while self.peek_at(j).is_some_and(char::is_whitespace) {
            j += 1;
        }
        (self.peek_at(j) == Some(':') && self.peek_at(j + 1) != Some(':')).then_some(k)
    }

    fn record(&mut self, path: String, start: Position) {
        let end = self.pos;
        self.out.push(Entry { path, start, end });
    }

    fn value(&mut self, path: &str) {
        self.skip_trivia();
        match self.peek() {
            Some('(') => self.group(path, ')'),
            Some('[') => self.group(path, ']'),
            Some('{') => self.map(path),
            Some('"') => self.string(),
            Some('\'') => {
                self.bump();
                while let Some(c) = self.bump() {
                    match c {
                        '\\' => {
                            self.bump();
                        }
                        '\'' => break,
                        _ => {}
                    }
                }
            }
            Some('r') if matches!(self.peek_at(1), Some('"' | '#')) => self.raw_string(),
            Some(c) if c.is_alphabetic() || c == '_' => {
                let name = self.ident();
                self.skip_trivia();
                if matches!(name.as_str(), "NaN" | "inf") {
                    self.numbers.push((path.to_string(), name));
                } else if self.peek() == Some('(') {
                    // An enum variant or `Some(..)`: transparent for paths, including
                    // the single value of a newtype variant.
                    self.group_with(path, ')', true);
                }
            }
            Some(_) => {
                let start = self.i;
                while self
                    .peek()
                    .is_some_and(|c| !c.is_whitespace() && !",)]}".contains(c))
                {
                    self.bump();
                }
                let token: String = self.chars[start..self.i].iter().collect();
                if token.starts_with(|c: char| c.is_ascii_digit() || "+-.".contains(c)) {
                    self.numbers.push((path.to_string(), token));
                }
            }
            None => {}
        }
    }

    /// `( ... )` or `[ ... ]`: struct fields when they start with `name:`, elements otherwise.
    fn group(&mut self, path: &str, close: char) {
        self.group_with(path, close, false);
    }

    /// With `newtype`, a first element that is not a field keeps the parent's path.
    fn group_with(&mut self, path: &str, close: char, newtype: bool) {
        if self.enter() {
            self.group_body(path, close, newtype);
        }
        self.depth -= 1;
    }

    fn group_body(&mut self, path: &str, close: char, newtype: bool) {
        self.bump();
        let mut index = 0;
        loop {
            self.skip_trivia();
            match self.peek() {
                None => return,
                Some(c) if c == close => {
                    self.bump();
                    return;
                }
                Some(',') => {
                    self.bump();
                    continue;
                }
                _ => {}
            }
            let start = self.pos;
            let child = if let Some(len) = self.at_field_name().filter(|_| close == ')') {
                let name: String = self.chars[self.i..self.i + len].iter().collect();
                self.ident();
                self.skip_trivia();
                self.bump(); // ':'
                join_field(path, &name)
            } else if newtype && index == 0 {
                index += 1;
                let before = self.i;
                self.value(path);
                if self.i == before {
                    self.bump();
                }
                continue;
            } else {
                let child = format!("{path}[{index}]");
                index += 1;
                child
            };
            let before = self.i;
            self.value(&child);
            self.record(child, start);
            if self.i == before {
                self.bump(); // never stall on unexpected input
            }
        }
    }

    fn map(&mut self, path: &str) {
        if self.enter() {
            self.map_body(path);
        }
        self.depth -= 1;
    }

    fn map_body(&mut self, path: &str) {
        self.bump();
        loop {
            self.skip_trivia();
            match self.peek() {
                None => return,
                Some('}') => {
                    self.bump();
                    return;
                }
                Some(',') => {
                    self.bump();
                    continue;
                }
                _ => {}
            }
            let start = self.pos;
            let key_start = self.i;
            self.value(path);
            let key: String = self.chars[key_start..self.i].iter().collect();
            let key = key.trim().trim_matches('"').to_string();
            self.skip_trivia();
            if self.peek() == Some(':') {
                self.bump();
            }
            let child = format!("{path}[{key}]");
            let before = self.i;
            self.value(&child);
            self.record(child, start);
            if self.i == before {
                self.bump();
            }
        }
    }

    fn string(&mut self) {
        self.bump();
        while let Some(c) = self.bump() {
            match c {
                '\\' => {
                    self.bump();
                }
                '"' => return,
                _ => {}
            }
        }
    }

    fn raw_string(&mut self) {
        self.bump(); // r
        let mut hashes = 0;
        while self.peek() == Some('#') {
            hashes += 1;
            self.bump();
        }
        self.bump(); // "
        while let Some(c) = self.bump() {
            if c == '"' && (0..hashes).all(|k| self.peek_at(k) == Some('#')) {
                for _ in 0..hashes {
                    self.bump();
                }
                return;
            }
        }
    }
}

fn join_field(path: &str, name: &str) -> String {
    if path.is_empty() {
        name.to_string()
    } else {
        format!("{path}.{name}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DOC: &str = r#"// a comment with (parens
Scenario(
    name: "x (y)",
    robots: [
        (
            name: "rover",
            kind: DiffDrive(wheel_radius_m: 0.05),
            sensors: (camera: Some((fov_deg: 190.0))),
        ),
    ],
    position_m: (1.0, 2.0, /* three */ 3.0),
)
"#;

    #[test]
    fn finds_nested_fields_through_variants_and_some() {
        let loc = Locations::scan(DOC);
        let at = |p: &str| loc.find(p).map(|p| (p.line, p.col));
        assert_eq!(at("name"), Some((3, 5)));
        assert_eq!(at("robots[0].name"), Some((6, 13)));
        assert_eq!(at("robots[0].kind.wheel_radius_m"), Some((7, 29)));
        assert_eq!(at("robots[0].sensors.camera.fov_deg"), Some((8, 37)));
        assert_eq!(at("position_m[2]"), Some((11, 40)));
    }

    #[test]
    fn missing_fields_fall_back_to_the_nearest_ancestor() {
        let loc = Locations::scan(DOC);
        let p = loc.find("robots[0].sensors.camera.rate_hz");
        assert_eq!(p.map(|p| (p.line, p.col)), Some((8, 23)));
        // No written ancestor: the document's own start.
        assert_eq!(
            loc.find("nothing.here").map(|p| (p.line, p.col)),
            Some((2, 1))
        );
        assert_eq!(Locations::scan("  // only a comment\n").find("x"), None);
    }

    #[test]
    fn path_at_gives_the_innermost_field() {
        let loc = Locations::scan(DOC);
        let p = loc.path_at(Position { line: 7, col: 45 });
        assert_eq!(p, Some("robots[0].kind.wheel_radius_m"));
    }
}
