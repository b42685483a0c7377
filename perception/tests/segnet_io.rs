//! Safetensors save/load: a model survives the round trip bit for bit (weights and
//! batch-norm statistics, so predictions are identical), and a file that does not fit says
//! exactly what is wrong: architecture field, format version, tensor shape, missing or
//! unexpected tensor, missing metadata, or a checkpoint offered as a model.

use std::collections::HashMap;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use roboloop_perception::Mask;
use roboloop_perception::segnet::{Model, ModelConfig, SegnetError, synthetic_floor_scene};
use safetensors::{Dtype, SafeTensors, tensor::TensorView};

/// Rewrites a model file: `edit` may change the metadata and the tensor list.
fn rewrite(
    bytes: &[u8],
    edit: impl FnOnce(&mut HashMap<String, String>, &mut Vec<(String, Vec<usize>, Vec<u8>)>),
) -> Vec<u8> {
    let (_, meta) = SafeTensors::read_metadata(bytes).expect("header");
    let mut meta = meta.metadata().clone().expect("metadata");
    let st = SafeTensors::deserialize(bytes).expect("tensors");
    let mut tensors: Vec<(String, Vec<usize>, Vec<u8>)> = st
        .tensors()
        .into_iter()
        .map(|(n, v)| (n, v.shape().to_vec(), v.data().to_vec()))
        .collect();
    edit(&mut meta, &mut tensors);
    let views: Vec<(String, TensorView<'_>)> = tensors
        .iter()
        .map(|(n, s, d)| {
            (
                n.clone(),
                TensorView::new(Dtype::F32, s.clone(), d).expect("view"),
            )
        })
        .collect();
    safetensors::serialize(views, Some(meta)).expect("serialise")
}

#[test]
fn round_trip_keeps_every_bit_and_every_prediction() {
    for config in [
        ModelConfig::binary_segnet(4),
        ModelConfig::real_segnet(4),
        ModelConfig::irdc(4),
    ] {
        let mut model = Model::new(config, 3).expect("valid");
        for p in &mut model.params.params {
            if p.name.ends_with("running_mean") {
                p.data.iter_mut().for_each(|v| *v = 0.25);
            }
        }
        let path = std::env::temp_dir().join(format!(
            "roboloop-segnet-{}-{}.safetensors",
            config.arch.name(),
            std::process::id()
        ));
        model.save(&path).expect("saves");
        let mut back = Model::load(&path, Some(&config)).expect("loads");
        std::fs::remove_file(&path).ok();
        assert_eq!(back.params, model.params);
        let scene = synthetic_floor_scene(40, 30, &mut ChaCha8Rng::seed_from_u64(1));
        let (mut a, mut b) = (Mask::default(), Mask::default());
        model.predict(&scene.rgb, 40, 30, &mut a).expect("predicts");
        back.predict(&scene.rgb, 40, 30, &mut b).expect("predicts");
        assert_eq!(a, b);
    }
}

#[test]
fn mismatches_are_named() {
    let config = ModelConfig::binary_segnet(4);
    let bytes = Model::new(config, 1)
        .expect("valid")
        .to_safetensors()
        .expect("bytes");

    let err = Model::from_safetensors(&bytes, Some(&ModelConfig::binary_segnet(8)))
        .expect_err("must be rejected");
    assert!(
        matches!(&err, SegnetError::ArchitectureMismatch { field: "width", expected, found }
            if expected == "8" && found == "4"),
        "{err}"
    );
    let err = Model::from_safetensors(&bytes, Some(&ModelConfig::real_segnet(4)))
        .expect_err("must be rejected");
    assert!(
        matches!(err, SegnetError::ArchitectureMismatch { field: "arch", .. }),
        "{err}"
    );

    let v2 = rewrite(&bytes, |m, _| {
        m.insert("version".into(), "2".into());
    });
    let err = Model::from_safetensors(&v2, None).expect_err("must be rejected");
    assert!(
        matches!(&err, SegnetError::Version { expected: 1, found } if found == "2"),
        "{err}"
    );

    // The header claims width 8 but the tensors are width 4.
    let wide = rewrite(&bytes, |m, _| {
        m.insert("width".into(), "8".into());
    });
    let err = Model::from_safetensors(&wide, None).expect_err("must be rejected");
    assert!(
        matches!(&err, SegnetError::ShapeMismatch { name, expected, found }
            if name == "stem.conv.weight" && expected == &vec![8, 3, 3, 3] && found == &vec![4, 3, 3, 3]),
        "{err}"
    );
    assert_eq!(
        err.to_string(),
        "model file: tensor 'stem.conv.weight' has shape [4, 3, 3, 3], expected [8, 3, 3, 3]"
    );

    let missing = rewrite(&bytes, |_, t| t.retain(|(n, _, _)| n != "psp.fuse.weight"));
    let err = Model::from_safetensors(&missing, None).expect_err("must be rejected");
    assert!(
        matches!(&err, SegnetError::MissingTensor { name } if name == "psp.fuse.weight"),
        "{err}"
    );

    let extra = rewrite(&bytes, |_, t| {
        t.push(("extra.weight".into(), vec![1], vec![0; 4]))
    });
    let err = Model::from_safetensors(&extra, None).expect_err("must be rejected");
    assert!(
        matches!(&err, SegnetError::UnexpectedTensor { name } if name == "extra.weight"),
        "{err}"
    );

    let no_arch = rewrite(&bytes, |m, _| {
        m.remove("arch");
    });
    let err = Model::from_safetensors(&no_arch, None).expect_err("must be rejected");
    assert!(
        matches!(err, SegnetError::MissingMetadata { key: "arch" }),
        "{err}"
    );

    let garbage =
        Model::from_safetensors(b"not a safetensors file", None).expect_err("must be rejected");
    assert!(matches!(garbage, SegnetError::Safetensors(_)), "{garbage}");

    let err = Model::load(std::path::Path::new("/nonexistent/model.safetensors"), None)
        .expect_err("must be rejected");
    assert!(
        err.to_string()
            .starts_with("/nonexistent/model.safetensors: "),
        "{err}"
    );
}

#[test]
fn a_checkpoint_is_not_a_model() {
    use roboloop_perception::segnet::{Adam, Checkpoint};
    let model = Model::new(ModelConfig::real_segnet(2), 1).expect("valid");
    let ck = Checkpoint {
        adam: Adam::new(&model.params, 1e-3),
        model,
        epochs_done: 1,
        history: Vec::new(),
    };
    let bytes = ck.to_safetensors().expect("bytes");
    let err = Model::from_safetensors(&bytes, None).expect_err("must be rejected");
    assert!(
        matches!(err, SegnetError::ArchitectureMismatch { field: "kind", .. }),
        "{err}"
    );
    let back = Checkpoint::from_safetensors(&bytes).expect("loads");
    assert_eq!(back.model.params, ck.model.params);
    assert_eq!(back.adam, ck.adam);
}
