//! The GPU deformation pass against its CPU reference, on the synthetic test clone.

use talkinghead::model::test_clone::test_clone_mesh;
use talkinghead::render::{deform_cpu, AdapterChoice, DeformData, GpuContext, GpuDeform};

#[test]
fn gpu_deformation_matches_the_cpu_reference() {
    let ctx = GpuContext::with_choice(AdapterChoice::Cpu).expect("a GPU adapter (lavapipe)");
    let data = DeformData::from_mesh(&test_clone_mesh());
    let gpu = GpuDeform::new(&ctx.device, &data);
    for params in [
        [0.0; 6],
        [1.5, 0.0, 0.0, 0.0, 0.0, 0.0],
        [1.0, -0.7, 1.5, -1.2, 0.8, 2.0],
        [-1.5, 1.5, -1.5, 1.5, -1.5, -1.5],
    ] {
        let got = gpu.run_and_read(&ctx.device, &ctx.queue, &params);
        let want = deform_cpu(&data, &params);
        assert_eq!(got.len(), want.len());
        let (mut dp, mut dn) = (0.0f32, 0.0f32);
        for (g, w) in got.iter().zip(&want) {
            for c in 0..3 {
                dp = dp.max((g.position[c] - w.position[c]).abs());
                dn = dn.max((g.normal[c] - w.normal[c]).abs());
            }
        }
        println!("{params:?}: max |Δposition| {dp:e} mm, max |Δnormal| {dn:e}");
        assert!(dp <= 1e-4, "positions differ by {dp} mm for {params:?}");
        assert!(dn <= 1e-4, "normals differ by {dn} for {params:?}");
    }
}

#[test]
fn deformation_moves_what_the_targets_say() {
    let mesh = test_clone_mesh();
    let data = DeformData::from_mesh(&mesh);
    let skin = data.part("skin").unwrap().clone();
    let open = deform_cpu(&data, &[1.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
    let jaw = &mesh.part("skin").unwrap().targets[0].deltas;
    for (v, d) in jaw.iter().enumerate() {
        let g = open[skin.first_vertex as usize + v].position;
        let m = mesh.part("skin").unwrap().positions[v];
        for c in 0..3 {
            assert!((g[c] - (m[c] + d[c])).abs() < 1e-4);
        }
    }
    // Welding: the two copies of a seam vertex get the same normal.
    let neutral = deform_cpu(&data, &[0.0; 6]);
    let p = &mesh.part("skin").unwrap().positions;
    let (a, b) = (73 * 10, 73 * 10 + 72);
    assert_eq!(p[a], p[b], "u = 0 and u = 1 share a position");
    assert_eq!(neutral[a].normal, neutral[b].normal);
    // Parts without targets keep their own normals (flat box faces).
    let teeth = data.part("upper_teeth").unwrap();
    let i = teeth.first_vertex as usize;
    assert_eq!(neutral[i].normal, data.neutral[i].normal);
}

/// On a clone of the generic head the pass adds the lip seal: the GPU and the CPU reference
/// agree, the seal closes the lips across the mouth at a closure, and leaves an open mouth as
/// the six targets put it.
#[test]
fn the_lip_seal_matches_on_gpu_and_cpu_and_closes_the_mouth() {
    use talkinghead::model::clone::assets_dir;
    use talkinghead::phonetics::articulation::realise;
    use talkinghead::phonetics::SpeakerModel;
    let dir = assets_dir().join("speakers/default");
    let mesh = talkinghead::model::read_glb(&dir.join("clone.glb")).unwrap();
    let data = DeformData::from_mesh(&mesh);
    let seal = data
        .lip_seal
        .as_ref()
        .expect("the default speaker has a lip seal");
    // A mesh that does not articulate (no targets: a synthetic photo's true configuration) is
    // drawn as it is.
    let mut fixed = mesh.clone();
    fixed.parts.iter_mut().for_each(|p| p.targets.clear());
    assert!(DeformData::from_mesh(&fixed).lip_seal.is_none());
    let model = SpeakerModel::load(&dir).unwrap();
    let (p, a) = (realise(&model, "p").unwrap(), realise(&model, "a").unwrap());
    assert!(seal.strength(&p) > 0.99, "{}", seal.strength(&p));
    assert_eq!(seal.strength(&a), 0.0);
    let ctx = GpuContext::with_choice(AdapterChoice::Cpu).expect("a GPU adapter (lavapipe)");
    let gpu = GpuDeform::new(&ctx.device, &data);
    for params in [p, a, [0.0; 6]] {
        let got = gpu.run_and_read(&ctx.device, &ctx.queue, &params);
        let want = deform_cpu(&data, &params);
        let dp = got
            .iter()
            .zip(&want)
            .flat_map(|(g, w)| (0..3).map(move |c| (g.position[c] - w.position[c]).abs()))
            .fold(0.0f32, f32::max);
        assert!(dp <= 1e-4, "positions differ by {dp} mm for {params:?}");
    }
    // At [p] the sealed skin differs from the six targets' only around the lips; at [a] not at
    // all.
    let skin = data.part("skin").unwrap();
    let plain = talkinghead::model::mesh::deform(mesh.part("skin").unwrap(), &p);
    let sealed = deform_cpu(&data, &p);
    let moved = (0..plain.len())
        .filter(|&v| {
            let s = sealed[skin.first_vertex as usize + v].position;
            (0..3).any(|c| (s[c] - plain[v][c]).abs() > 1e-3)
        })
        .count();
    assert!(
        moved > 20 && moved < plain.len() / 10,
        "{moved} vertices moved"
    );
    let plain_a = talkinghead::model::mesh::deform(mesh.part("skin").unwrap(), &a);
    let sealed_a = deform_cpu(&data, &a);
    for (v, q) in plain_a.iter().enumerate() {
        let s = sealed_a[skin.first_vertex as usize + v].position;
        assert!((0..3).all(|c| (s[c] - q[c]).abs() < 1e-3));
    }
}
