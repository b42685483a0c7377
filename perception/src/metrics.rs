//! Segmentation scores: IoU, Dice, pixel accuracy, precision and recall.
//!
//! Input: a predicted and a ground-truth [`Mask`] of the same size (any non-zero byte is the
//! positive class). Output: a [`Confusion`] count, and scores derived from it. The
//! Binary-SegNet seed reports IoU = overlap / union (Eq. 7), mean IoU over the classes
//! (Eq. 8), Dice = 2|A n B| / (|A| + |B|) (Eq. 9) and mean Dice (Eq. 10), 83.15 % and 88.2 %
//! on its data. Here the two classes are "positive" and "negative" (e.g. floor and not
//! floor), so the means are over those two.
//!
//! Over many frames, [`Confusion::add`] sums the counts, giving dataset-level scores (the
//! Cityscapes convention: one IoU from the summed counts, not the average of per-frame
//! IoUs). A score whose denominator is zero (a class absent from both masks) is `None`, and
//! the means average only the defined classes.

use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::mask::Mask;

/// Pixel counts of a binary prediction against the truth.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Confusion {
    /// Predicted positive, truly positive.
    pub true_positive: u64,
    /// Predicted positive, truly negative.
    pub false_positive: u64,
    /// Predicted negative, truly positive.
    pub false_negative: u64,
    /// Predicted negative, truly negative.
    pub true_negative: u64,
}

/// Every score of one [`Confusion`], as fractions in [0, 1].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SegmentationScores {
    /// IoU of the positive class.
    pub iou_positive: Option<f64>,
    /// IoU of the negative class.
    pub iou_negative: Option<f64>,
    /// Mean IoU over the defined classes (Binary-SegNet Eq. 8).
    pub mean_iou: Option<f64>,
    /// Dice (F1) of the positive class.
    pub dice_positive: Option<f64>,
    /// Dice of the negative class.
    pub dice_negative: Option<f64>,
    /// Mean Dice over the defined classes (Binary-SegNet Eq. 10).
    pub mean_dice: Option<f64>,
    /// Fraction of pixels labelled correctly.
    pub pixel_accuracy: Option<f64>,
    /// Of the predicted positives, the fraction truly positive.
    pub precision: Option<f64>,
    /// Of the true positives, the fraction predicted positive.
    pub recall: Option<f64>,
}

fn ratio(num: u64, den: u64) -> Option<f64> {
    (den > 0).then(|| num as f64 / den as f64)
}

fn mean(a: Option<f64>, b: Option<f64>) -> Option<f64> {
    match (a, b) {
        (Some(a), Some(b)) => Some(0.5 * (a + b)),
        (a, None) => a,
        (None, b) => b,
    }
}

impl Confusion {
    /// The counts of one frame.
    pub fn from_masks(predicted: &Mask, truth: &Mask) -> Result<Self> {
        let mut c = Self::default();
        c.add_masks(predicted, truth)?;
        Ok(c)
    }

    /// Adds one frame's counts; fails (adding nothing) if the masks differ in size.
    pub fn add_masks(&mut self, predicted: &Mask, truth: &Mask) -> Result<()> {
        predicted.check_same_size(truth, "predicted vs truth mask")?;
        // Three branch-free sums the compiler vectorises (a histogram indexed by the pixel
        // pair serialises on its counters); the four cells follow from them. Chunks keep
        // the u32 sums exact for any image size.
        let (mut predicted_on, mut truth_on, mut both_on) = (0u64, 0u64, 0u64);
        for (p, t) in predicted
            .data
            .chunks(1 << 20)
            .zip(truth.data.chunks(1 << 20))
        {
            let (mut sp, mut st, mut sb) = (0u32, 0u32, 0u32);
            for (&p, &t) in p.iter().zip(t) {
                let (p, t) = (u32::from(p != 0), u32::from(t != 0));
                sp += p;
                st += t;
                sb += p & t;
            }
            predicted_on += u64::from(sp);
            truth_on += u64::from(st);
            both_on += u64::from(sb);
        }
        let total = predicted.data.len() as u64;
        self.true_positive += both_on;
        self.false_positive += predicted_on - both_on;
        self.false_negative += truth_on - both_on;
        self.true_negative += total + both_on - predicted_on - truth_on;
        Ok(())
    }

    /// Adds another confusion's counts (e.g. from another frame or thread).
    pub fn add(&mut self, other: &Confusion) {
        self.true_positive += other.true_positive;
        self.false_positive += other.false_positive;
        self.false_negative += other.false_negative;
        self.true_negative += other.true_negative;
    }

    /// Total pixels counted.
    pub fn total(&self) -> u64 {
        self.true_positive + self.false_positive + self.false_negative + self.true_negative
    }

    /// IoU of the positive class: TP / (TP + FP + FN).
    pub fn iou_positive(&self) -> Option<f64> {
        let union = self.true_positive + self.false_positive + self.false_negative;
        ratio(self.true_positive, union)
    }

    /// IoU of the negative class: TN / (TN + FP + FN).
    pub fn iou_negative(&self) -> Option<f64> {
        let union = self.true_negative + self.false_positive + self.false_negative;
        ratio(self.true_negative, union)
    }

    /// Mean IoU over the two classes (those defined).
    pub fn mean_iou(&self) -> Option<f64> {
        mean(self.iou_positive(), self.iou_negative())
    }

    /// Dice of the positive class: 2 TP / (2 TP + FP + FN).
    pub fn dice_positive(&self) -> Option<f64> {
        let den = 2 * self.true_positive + self.false_positive + self.false_negative;
        ratio(2 * self.true_positive, den)
    }

    /// Dice of the negative class: 2 TN / (2 TN + FP + FN).
    pub fn dice_negative(&self) -> Option<f64> {
        let den = 2 * self.true_negative + self.false_positive + self.false_negative;
        ratio(2 * self.true_negative, den)
    }

    /// Mean Dice over the two classes (those defined).
    pub fn mean_dice(&self) -> Option<f64> {
        mean(self.dice_positive(), self.dice_negative())
    }

    /// (TP + TN) / total.
    pub fn pixel_accuracy(&self) -> Option<f64> {
        ratio(self.true_positive + self.true_negative, self.total())
    }

    /// TP / (TP + FP).
    pub fn precision(&self) -> Option<f64> {
        ratio(self.true_positive, self.true_positive + self.false_positive)
    }

    /// TP / (TP + FN).
    pub fn recall(&self) -> Option<f64> {
        ratio(self.true_positive, self.true_positive + self.false_negative)
    }

    /// All scores at once.
    pub fn scores(&self) -> SegmentationScores {
        SegmentationScores {
            iou_positive: self.iou_positive(),
            iou_negative: self.iou_negative(),
            mean_iou: self.mean_iou(),
            dice_positive: self.dice_positive(),
            dice_negative: self.dice_negative(),
            mean_dice: self.mean_dice(),
            pixel_accuracy: self.pixel_accuracy(),
            precision: self.precision(),
            recall: self.recall(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: Option<f64>, b: f64) -> bool {
        a.is_some_and(|a| (a - b).abs() < 1e-12)
    }

    #[test]
    fn hand_computed_case() {
        // 4x2 masks. truth: 1 1 1 0 / 0 0 0 0 ; predicted: 1 1 0 1 / 1 0 0 0.
        let truth = Mask::from_data(4, 2, vec![1, 1, 1, 0, 0, 0, 0, 0]).expect("ok");
        let pred = Mask::from_data(4, 2, vec![1, 1, 0, 1, 1, 0, 0, 0]).expect("ok");
        let c = Confusion::from_masks(&pred, &truth).expect("same size");
        assert_eq!(
            c,
            Confusion {
                true_positive: 2,
                false_positive: 2,
                false_negative: 1,
                true_negative: 3
            }
        );
        assert!(close(c.iou_positive(), 2.0 / 5.0));
        assert!(close(c.iou_negative(), 3.0 / 6.0));
        assert!(close(c.mean_iou(), 0.45));
        assert!(close(c.dice_positive(), 4.0 / 7.0));
        assert!(close(c.dice_negative(), 6.0 / 9.0));
        assert!(close(c.mean_dice(), 0.5 * (4.0 / 7.0 + 6.0 / 9.0)));
        assert!(close(c.pixel_accuracy(), 5.0 / 8.0));
        assert!(close(c.precision(), 0.5));
        assert!(close(c.recall(), 2.0 / 3.0));
        // Dice = 2 IoU / (1 + IoU) for each class.
        let iou = 0.4;
        assert!(close(c.dice_positive(), 2.0 * iou / (1.0 + iou)));
    }

    #[test]
    fn perfect_prediction_and_undefined_classes() {
        let all = Mask::from_data(2, 2, vec![1; 4]).expect("ok");
        let c = Confusion::from_masks(&all, &all).expect("same size");
        assert!(close(c.iou_positive(), 1.0) && close(c.mean_iou(), 1.0));
        assert_eq!(c.iou_negative(), None, "negative class absent from both");
        let none = Mask::new(2, 2);
        let c = Confusion::from_masks(&none, &all).expect("same size");
        assert!(close(c.iou_positive(), 0.0) && close(c.recall(), 0.0));
        assert_eq!(c.precision(), None);
        assert_eq!(Confusion::default().scores().mean_iou, None);
    }

    #[test]
    fn accumulation_sums_counts_across_frames() {
        let a = Mask::from_data(2, 1, vec![1, 0]).expect("ok");
        let b = Mask::from_data(2, 1, vec![1, 1]).expect("ok");
        let mut acc = Confusion::default();
        acc.add_masks(&a, &b).expect("same size");
        acc.add_masks(&b, &b).expect("same size");
        // Frame 1: TP 1, FN 1. Frame 2: TP 2. Dataset IoU = 3 / 4, not mean(1/2, 1).
        assert!(close(acc.iou_positive(), 0.75));
        let mut other = Confusion::default();
        other.add(&acc);
        assert_eq!(other, acc);
        assert!(acc.add_masks(&a, &Mask::new(1, 2)).is_err());
        assert_eq!(acc.total(), 4);
    }
}
