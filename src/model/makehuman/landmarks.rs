//! MPEG-4 facial feature points (FDP) on the neutral generic head, each picked by a geometric
//! rule written next to it (and copied into `head.ron`), and the FAPU measured from them.
//!
//! Conventions: bite-plane frame in mm (x to the speaker's left, y up, z forward); "left" is the
//! speaker's left, as in MPEG-4. "Midline" means |x| < 0.5 mm (hm08 is symmetric, its midline
//! vertices have x = 0). "Front-facing" means a normal with z > 0.2. The lower lip and the chin
//! are told from the upper lip by the Face Unit `jawOpen`: a skin vertex is "on the jaw" when
//! jawOpen moves it by more than a quarter of its largest skin displacement. The lips are where
//! MakeHuman's lip mask (`mpfb_lips.jpg`, sampled at the vertex's UV) exceeds one half. The eye
//! openings are where the eyeballs are seen through the lids in a front view.

use std::collections::BTreeMap;

use super::ImportError;
use crate::model::generic::UvTransform;
use crate::model::mesh::{MeshSet, Part};
use crate::model::raster::ZBuffer;
use crate::model::speaker::Fapu;

/// What the rules look at.
pub struct Inputs<'a> {
    pub head: &'a MeshSet,
    pub sources: &'a BTreeMap<String, Vec<u32>>,
    pub skin_uv: &'a UvTransform,
    pub lips_mask: &'a image::GrayImage,
}

/// The picked points.
pub struct Picked {
    pub points: BTreeMap<String, u32>,
    pub rules: BTreeMap<String, String>,
    pub eye_points: BTreeMap<String, u32>,
    pub fapu: Fapu,
}

struct Ctx<'a> {
    p: &'a [[f32; 3]],
    n: &'a [[f32; 3]],
    lips: Vec<bool>,
    jaw: Vec<bool>,
    points: BTreeMap<String, u32>,
    rules: BTreeMap<String, String>,
}

fn geo(what: String) -> ImportError {
    ImportError::Geometry(what)
}

impl Ctx<'_> {
    fn x(&self, i: u32) -> f32 {
        self.p[i as usize][0]
    }
    fn y(&self, i: u32) -> f32 {
        self.p[i as usize][1]
    }
    fn z(&self, i: u32) -> f32 {
        self.p[i as usize][2]
    }
    fn mid(&self, i: u32) -> bool {
        self.x(i).abs() < 0.5
    }
    fn front(&self, i: u32) -> bool {
        self.n[i as usize][2] > 0.2
    }
    fn at(&self, fdp: &str) -> [f32; 3] {
        self.p[self.points[fdp] as usize]
    }
    /// Records the vertex maximising `score` among those passing `keep`.
    fn pick(
        &mut self,
        fdp: &str,
        rule: &str,
        keep: impl Fn(&Self, u32) -> bool,
        score: impl Fn(&Self, u32) -> f32,
    ) -> Result<u32, ImportError> {
        let best = (0..self.p.len() as u32)
            .filter(|&i| keep(self, i))
            .max_by(|&a, &b| score(self, a).total_cmp(&score(self, b)))
            .ok_or_else(|| geo(format!("no skin vertex fits the rule of FDP {fdp}: {rule}")))?;
        self.points.insert(fdp.to_string(), best);
        self.rules.insert(fdp.to_string(), rule.to_string());
        Ok(best)
    }
}

/// (left, right) twins: the right one is picked as the mirror image of the left one.
const MIRRORED: [(&str, &str); 15] = [
    ("8.3", "8.4"),
    ("8.5", "8.6"),
    ("8.7", "8.8"),
    ("9.1", "9.2"),
    ("3.7", "3.12"),
    ("3.11", "3.8"),
    ("3.1", "3.2"),
    ("3.3", "3.4"),
    ("4.1", "4.2"),
    ("4.3", "4.4"),
    ("4.5", "4.6"),
    ("5.1", "5.2"),
    ("5.3", "5.4"),
    ("2.13", "2.14"),
    ("11.3", "11.2"),
];

/// Picks the feature points; an error names the rule that found no vertex.
pub fn pick(inp: &Inputs) -> Result<Picked, ImportError> {
    let skin = inp
        .head
        .part("skin")
        .ok_or_else(|| geo("no skin part".into()))?;
    let eyes = inp
        .head
        .part("eyes")
        .ok_or_else(|| geo("no eyes part".into()))?;
    let jaw_field = skin
        .target("jawOpen")
        .ok_or_else(|| geo("the Face Unit jawOpen does not move the skin".into()))?;
    let len = |d: &[f32; 3]| (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    let jmax = jaw_field.deltas.iter().map(len).fold(0.0, f32::max);
    let (w, h) = inp.lips_mask.dimensions();
    let lips = skin
        .uvs
        .iter()
        .map(|&uv| {
            let s = inp.skin_uv.apply(uv);
            let px = ((s[0] * w as f64) as i64).clamp(0, w as i64 - 1) as u32;
            let py = ((s[1] * h as f64) as i64).clamp(0, h as i64 - 1) as u32;
            inp.lips_mask.get_pixel(px, py)[0] > 127
        })
        .collect();
    let mut c = Ctx {
        p: &skin.positions,
        n: &skin.normals,
        lips,
        jaw: jaw_field
            .deltas
            .iter()
            .map(|d| len(d) > 0.25 * jmax)
            .collect(),
        points: BTreeMap::new(),
        rules: BTreeMap::new(),
    };

    // Pupils: the most forward vertex of each eyeball.
    let eye_front = |left: bool| {
        (0..eyes.positions.len() as u32)
            .filter(|&i| (eyes.positions[i as usize][0] > 0.0) == left)
            .max_by(|&a, &b| {
                eyes.positions[a as usize][2].total_cmp(&eyes.positions[b as usize][2])
            })
    };
    let (Some(pl), Some(pr)) = (eye_front(true), eye_front(false)) else {
        return Err(geo("the eyes part lacks a left or a right eyeball".into()));
    };
    let pupil_l = eyes.positions[pl as usize];
    let pupil_r = eyes.positions[pr as usize];
    let mut eye_points = BTreeMap::new();
    eye_points.insert("3.5".to_string(), pl);
    eye_points.insert("3.6".to_string(), pr);

    midline(&mut c, pupil_l[1])?;
    lip_contour(&mut c)?;
    nostrils(&mut c)?;
    eyes_and_lids(&mut c, skin, eyes, [pupil_l, pupil_r])?;
    eyebrows(&mut c, [pupil_l, pupil_r])?;
    cheeks(&mut c)?;
    jaw_and_skull(&mut c)?;
    mirror_right_side(&mut c)?;
    let y915 = c.at("9.15")[1];
    let (x83, x84) = (c.at("8.3")[0], c.at("8.4")[0]);
    let iris = ((c.at("3.1")[1] - c.at("3.3")[1]) + (c.at("3.2")[1] - c.at("3.4")[1])) / 2.0;
    let fapu = Fapu {
        es0: (pupil_l[0] - pupil_r[0]) as f64,
        irisd0: iris as f64,
        ens0: ((pupil_l[1] + pupil_r[1]) / 2.0 - y915) as f64,
        mns0: (y915 - c.at("2.2")[1]) as f64,
        mw0: (x83 - x84) as f64,
    };
    Ok(Picked {
        points: c.points,
        rules: c.rules,
        eye_points,
        fapu,
    })
}

/// The nose tip, the middles of both lip contours, the subnasale and the chin, all on the midline.
fn midline(c: &mut Ctx, pupil_y: f32) -> Result<(), ImportError> {
    // Nose and lips on the midline.
    c.pick(
        "9.3",
        "nose tip: the most forward front-facing midline vertex between the incisal edge and the pupils' height",
        |c, i| c.mid(i) && c.front(i) && c.y(i) > 0.0 && c.y(i) < pupil_y,
        |c, i| c.z(i),
    )?;
    c.pick(
        "8.1",
        "upper lip middle (outer contour): the most forward front-facing midline lip vertex not on the jaw",
        |c, i| c.mid(i) && c.front(i) && c.lips[i as usize] && !c.jaw[i as usize],
        |c, i| c.z(i),
    )?;
    c.pick(
        "8.2",
        "lower lip middle (outer contour): the most forward front-facing midline lip vertex on the jaw",
        |c, i| c.mid(i) && c.front(i) && c.lips[i as usize] && c.jaw[i as usize],
        |c, i| c.z(i),
    )?;
    let z81 = c.at("8.1")[2];
    c.pick(
        "2.2",
        "upper lip middle (inner contour): the lowest midline lip vertex not on the jaw, within 6 mm of 8.1's depth",
        |c, i| c.mid(i) && c.lips[i as usize] && !c.jaw[i as usize] && c.z(i) > z81 - 6.0,
        |c, i| -c.y(i),
    )?;
    let z82 = c.at("8.2")[2];
    c.pick(
        "2.3",
        "lower lip middle (inner contour): the highest midline lip vertex on the jaw, within 6 mm of 8.2's depth",
        |c, i| c.mid(i) && c.lips[i as usize] && c.jaw[i as usize] && c.z(i) > z82 - 6.0,
        |c, i| c.y(i),
    )?;
    let (y81, y93) = (c.at("8.1")[1], c.at("9.3")[1]);
    c.pick(
        "9.15",
        "bottom middle edge of the nose (subnasale): the deepest front-facing midline vertex between 8.1 and 9.3 in height, less than 15 mm behind 8.1",
        |c, i| c.mid(i) && c.front(i) && c.y(i) > y81 && c.y(i) < y93 && c.z(i) > z81 - 15.0,
        |c, i| -c.z(i),
    )?;
    let y82 = c.at("8.2")[1];
    c.pick(
        "2.10",
        "chin boss (pogonion): the most forward front-facing midline vertex on the jaw at least 12 mm below 8.2",
        |c, i| c.mid(i) && c.front(i) && c.jaw[i as usize] && c.y(i) < y82 - 12.0,
        |c, i| c.z(i),
    )?;
    let y210 = c.at("2.10")[1];
    c.pick(
        "2.1",
        "bottom of the chin (gnathion): the midline vertex below 2.10 furthest along the forward-down diagonal (max z − y)",
        |c, i| c.mid(i) && c.y(i) < y210 && c.jaw[i as usize],
        |c, i| c.z(i) - c.y(i),
    )?;

    Ok(())
}

/// The lip corners and the outer contour's mid points.
fn lip_contour(c: &mut Ctx) -> Result<(), ImportError> {
    // Lip corners and mid-contour points.
    c.pick(
        "8.3",
        "left corner of the outer lip contour: the leftmost lip vertex",
        |c, i| c.lips[i as usize] && c.x(i) > 0.0,
        |c, i| c.x(i),
    )?;
    c.pick(
        "8.4",
        "right corner of the outer lip contour: the rightmost lip vertex",
        |c, i| c.lips[i as usize] && c.x(i) < 0.0,
        |c, i| -c.x(i),
    )?;
    let (x83, x84) = (c.at("8.3")[0], c.at("8.4")[0]);
    for (fdp, xm, upper, rule) in [
        ("8.5", x83 / 2.0, true, "upper outer lip contour midway between 8.1 and 8.3: the highest lip vertex off the jaw within 2 mm of x = x(8.3)/2"),
        ("8.6", x84 / 2.0, true, "upper outer lip contour midway between 8.1 and 8.4: the highest lip vertex off the jaw within 2 mm of x = x(8.4)/2"),
        ("8.7", x83 / 2.0, false, "lower outer lip contour midway between 8.2 and 8.3: the lowest lip vertex on the jaw within 2 mm of x = x(8.3)/2"),
        ("8.8", x84 / 2.0, false, "lower outer lip contour midway between 8.2 and 8.4: the lowest lip vertex on the jaw within 2 mm of x = x(8.4)/2"),
    ] {
        c.pick(
            fdp,
            rule,
            |c, i| c.lips[i as usize] && c.jaw[i as usize] != upper && (c.x(i) - xm).abs() < 2.0,
            |c, i| if upper { c.y(i) } else { -c.y(i) },
        )?;
    }

    Ok(())
}

/// The nostrils: the widest points of the nose.
fn nostrils(c: &mut Ctx) -> Result<(), ImportError> {
    let y93 = c.at("9.3")[1];
    // Nostrils: the widest points of the nose.
    let (y915, z915) = (c.at("9.15")[1], c.at("9.15")[2]);
    for (fdp, sign, rule) in [
        ("9.1", 1.0f32, "left nostril border (ala): the leftmost vertex with height between 9.15 − 2 mm and 9.3 + 5 mm and depth in front of 9.15 − 5 mm, |x| < 30 mm"),
        ("9.2", -1.0, "right nostril border (ala): the rightmost vertex with height between 9.15 − 2 mm and 9.3 + 5 mm and depth in front of 9.15 − 5 mm, |x| < 30 mm"),
    ] {
        c.pick(
            fdp,
            rule,
            |c, i| {
                c.y(i) > y915 - 2.0
                    && c.y(i) < y93 + 5.0
                    && c.z(i) > z915 - 5.0
                    && c.x(i).abs() < 30.0
                    && c.x(i) * sign > 0.0
            },
            |c, i| c.x(i) * sign,
        )?;
    }

    Ok(())
}

/// The eye corners and the middles of the eyelids, from the eyeball seen through the lids.
fn eyes_and_lids(
    c: &mut Ctx,
    skin: &Part,
    eyes: &Part,
    pupils: [[f32; 3]; 2],
) -> Result<(), ImportError> {
    let [pupil_l, pupil_r] = pupils;
    // Eyes: the palpebral opening is where the eyeball is seen from the front (an orthographic
    // z-buffer of skin and eyes, 0.1 mm pixels); each point is the skin vertex nearest the
    // extreme visible eyeball pixel.
    for (left, pupil) in [(true, pupil_l), (false, pupil_r)] {
        let seen = visible_eye(skin, eyes, pupil);
        if seen.is_empty() {
            return Err(geo(
                "no part of the eyeball is visible through the eyelids".into()
            ));
        }
        let s = if left { 1.0f32 } else { -1.0 };
        let (outer, inner, up, low) = if left {
            ("3.7", "3.11", "3.1", "3.3")
        } else {
            ("3.12", "3.8", "3.2", "3.4")
        };
        let side = if left { "left" } else { "right" };
        let ext = |score: &dyn Fn(&[f32; 3]) -> f32, near_pupil: bool| {
            seen.iter()
                .filter(|q| !near_pupil || (q[0] - pupil[0]).abs() < 0.5)
                .max_by(|a, b| score(a).total_cmp(&score(b)))
                .copied()
        };
        let targets = [
            (outer, ext(&|q| q[0] * s, false), format!("outer corner of the {side} eye: the skin vertex nearest the visible eyeball point furthest from the midline (front orthographic view)")),
            (inner, ext(&|q| -q[0] * s, false), format!("inner corner of the {side} eye: the skin vertex nearest the visible eyeball point nearest the midline")),
            (up, ext(&|q| q[1], true), format!("middle of the {side} upper eyelid: the skin vertex nearest the highest visible eyeball point above the pupil")),
            (low, ext(&|q| -q[1], true), format!("middle of the {side} lower eyelid: the skin vertex nearest the lowest visible eyeball point below the pupil")),
        ];
        for (fdp, q, rule) in targets {
            let q = q.ok_or_else(|| {
                geo(format!(
                    "FDP {fdp}: no visible eyeball point above or below the pupil"
                ))
            })?;
            c.pick(
                fdp,
                &rule,
                |_, _| true,
                |c, i| {
                    let p = c.p[i as usize];
                    -((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2))
                },
            )?;
        }
    }

    Ok(())
}

/// The inner ends, tops and outer ends of the eyebrows.
fn eyebrows(c: &mut Ctx, pupils: [[f32; 3]; 2]) -> Result<(), ImportError> {
    let [pupil_l, pupil_r] = pupils;
    // Eyebrows: the brow ridge (most forward point) 5–30 mm above the upper lid, above the inner
    // corner, the pupil and 5 mm beyond the outer corner.
    for (left, pupil) in [(true, pupil_l), (false, pupil_r)] {
        let (up, outer_c, inner_c) = if left {
            ("3.1", "3.7", "3.11")
        } else {
            ("3.2", "3.12", "3.8")
        };
        let s = if left { 1.0f32 } else { -1.0 };
        let ylid = c.at(up)[1];
        let names = if left {
            ["4.1", "4.3", "4.5"]
        } else {
            ["4.2", "4.4", "4.6"]
        };
        let xs = [c.at(inner_c)[0], pupil[0], c.at(outer_c)[0] + 5.0 * s];
        let what = ["inner end", "top", "outer end"];
        let side = if left { "left" } else { "right" };
        for k in 0..3 {
            let xk = xs[k];
            c.pick(
                names[k],
                &format!("{} of the {side} eyebrow: the most forward front-facing vertex 5–30 mm above the upper lid and within 3 mm of x = {}", what[k], ["x(inner eye corner)", "x(pupil)", "x(outer eye corner) + 5 mm outwards"][k]),
                |c, i| c.front(i) && (c.x(i) - xk).abs() < 3.0 && c.y(i) > ylid + 5.0 && c.y(i) < ylid + 30.0,
                |c, i| c.z(i),
            )?;
        }
    }

    Ok(())
}

/// The cheekbones and the cheeks.
fn cheeks(c: &mut Ctx) -> Result<(), ImportError> {
    let (y915, y81) = (c.at("9.15")[1], c.at("8.1")[1]);
    // Cheeks.
    for (left, fdp_bone, fdp_cheek) in [(true, "5.3", "5.1"), (false, "5.4", "5.2")] {
        let outer = c.at(if left { "3.7" } else { "3.12" });
        let corner = c.at(if left { "8.3" } else { "8.4" });
        let side = if left { "left" } else { "right" };
        let t = [outer[0], outer[1] - 18.0];
        c.pick(
            fdp_bone,
            &format!("{side} cheekbone: the most forward front-facing vertex within 3 mm (x, y) of 18 mm below the outer eye corner"),
            |c, i| c.front(i) && (c.x(i) - t[0]).abs() < 3.0 && (c.y(i) - t[1]).abs() < 3.0,
            |c, i| c.z(i),
        )?;
        let t = [(outer[0] + corner[0]) / 2.0, (y915 + y81) / 2.0];
        c.pick(
            fdp_cheek,
            &format!("{side} cheek: the most forward front-facing vertex within 3 mm (x, y) of x midway between the outer eye and lip corners, y midway between 9.15 and 8.1"),
            |c, i| c.front(i) && (c.x(i) - t[0]).abs() < 3.0 && (c.y(i) - t[1]).abs() < 3.0,
            |c, i| c.z(i),
        )?;
    }

    Ok(())
}

/// The jaw angles, the top of the skull and the hairline.
fn jaw_and_skull(c: &mut Ctx) -> Result<(), ImportError> {
    let y915 = c.at("9.15")[1];
    // Jaw angles (gonion): the jaw vertex furthest back and down on each side.
    for (fdp, s, side) in [("2.13", 1.0f32, "left"), ("2.14", -1.0, "right")] {
        c.pick(
            fdp,
            &format!("{side} corner of the jaw bone (gonion): among jaw vertices more than 30 mm from the midline, the one with the least y + z (furthest back and down)"),
            |c, i| c.jaw[i as usize] && c.x(i) * s > 30.0,
            |c, i| -(c.y(i) + c.z(i)),
        )?;
    }

    // Skull and hairline (the canon of facial thirds: the hairline is as far above the brows as
    // the brows are above the subnasale).
    c.pick(
        "11.4",
        "top of the skull: the highest skin vertex",
        |_, _| true,
        |c, i| c.y(i),
    )?;
    let brow = (c.at("4.1")[1] + c.at("4.2")[1]) / 2.0;
    let hair_y = brow + (brow - y915);
    c.pick(
        "11.1",
        "middle of the hairline: the front-facing midline vertex nearest the height brow + (brow − 9.15), brow the mean height of 4.1 and 4.2 (facial thirds)",
        |c, i| c.mid(i) && c.front(i),
        |c, i| -(c.y(i) - hair_y).abs(),
    )?;
    for (fdp, brow_top, side) in [("11.3", "4.3", "left"), ("11.2", "4.4", "right")] {
        let xt = c.at(brow_top)[0];
        c.pick(
            fdp,
            &format!("{side} end of the hairline over the forehead: the most forward vertex within 5 mm of x({brow_top}) and of 11.1's height"),
            |c, i| (c.x(i) - xt).abs() < 5.0 && (c.y(i) - hair_y).abs() < 5.0,
            |c, i| c.z(i),
        )?;
    }

    Ok(())
}

/// The right-side twins, mirrored from the left.
fn mirror_right_side(c: &mut Ctx) -> Result<(), ImportError> {
    // hm08 is symmetric but MakeHuman's lip mask is painted by hand and ties break unevenly:
    // each right-side point is the mirror image of its left-side twin.
    for (l, r) in MIRRORED {
        let q = c.at(l);
        c.pick(
            r,
            &format!("mirror image of {l}: the skin vertex nearest (−x, y, z) of {l}"),
            |_, _| true,
            |c, i| {
                let p = c.p[i as usize];
                -((p[0] + q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2))
            },
        )?;
    }

    Ok(())
}

/// The eyeball points seen from the front around one pupil (±25 mm window, 0.1 mm pixels).
fn visible_eye(skin: &Part, eyes: &Part, pupil: [f32; 3]) -> Vec<[f32; 3]> {
    let half = 25.0;
    let px = 0.1;
    let size = (2.0 * half / px) as usize;
    let mut zb = ZBuffer::new(size, size, pupil[0] - half, pupil[1] + half, px);
    zb.draw(0, &skin.positions, &skin.indices);
    zb.draw(1, &eyes.positions, &eyes.indices);
    let mut out = Vec::new();
    for row in 0..size {
        for col in 0..size {
            let k = row * size + col;
            if let Some((1, _)) = zb.hit[k] {
                let w = zb.world(col, row);
                out.push([w[0], w[1], zb.depth[k]]);
            }
        }
    }
    out
}
