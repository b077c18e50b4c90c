//! Pictures of a gait: the robot's capsules projected on a plane, frame by frame, written as an
//! animated SVG (SMIL, plays in any browser) or an animated GIF.

#[cfg(feature = "gif")]
use std::io::Write;
use std::path::Path;

use crate::env::{MultiAgentEnv, Robot, TaskId};
use crate::error::{Error, Result};
use crate::physics::math::{add, quat_rotate, scale, sub};
use crate::physics::model::Shape;

/// Which plane the camera looks at.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum View {
    /// x horizontal, z up (HalfCheetah, Ant).
    Side,
    /// x horizontal, y up (Swimmer).
    Top,
}

/// A capsule (or sphere: `a == b`) in projected coordinates.
#[derive(Debug, Clone, Copy)]
pub struct Stroke {
    /// One end of the capsule's axis segment, in world metres on the view plane.
    pub a: [f64; 2],
    /// The other end of the axis segment (m).
    pub b: [f64; 2],
    /// Capsule radius (m).
    pub radius: f64,
}

/// The projected capsules of the current state of `env`.
pub fn snapshot(env: &MultiAgentEnv, view: View) -> Vec<Stroke> {
    let model = env.model();
    let mut out = Vec::new();
    for (l, link) in model.links.iter().enumerate() {
        let pose = env.backend().link_pose(l);
        for g in &link.geoms {
            let gp = pose.compose(&g.pose);
            let (half, radius) = match g.shape {
                Shape::Capsule {
                    radius,
                    half_length,
                } => (half_length, radius),
                Shape::Sphere { radius } => (0.0, radius),
            };
            let axis = quat_rotate(gp.quat, [0.0, 0.0, 1.0]);
            let p = add(gp.pos, scale(axis, half));
            let q = sub(gp.pos, scale(axis, half));
            let proj = |v: [f64; 3]| match view {
                View::Side => [v[0], v[2]],
                View::Top => [v[0], v[1]],
            };
            out.push(Stroke {
                a: proj(p),
                b: proj(q),
                radius,
            });
        }
    }
    out
}

fn bounds(frames: &[Vec<Stroke>]) -> [f64; 4] {
    let mut b = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    for s in frames.iter().flatten() {
        for p in [s.a, s.b] {
            b[0] = b[0].min(p[0] - s.radius);
            b[1] = b[1].min(p[1] - s.radius);
            b[2] = b[2].max(p[0] + s.radius);
            b[3] = b[3].max(p[1] + s.radius);
        }
    }
    let pad = 0.2;
    [b[0] - pad, b[1] - pad, b[2] + pad, b[3] + pad]
}

/// An animated SVG: one group per frame, shown in turn; a faint strobe of every 10th frame and
/// the ground line stay visible, so the still image tells the story too.
pub fn write_svg(
    path: &Path,
    frames: &[Vec<Stroke>],
    frame_dt: f64,
    view: View,
    title: &str,
) -> Result<()> {
    let [x0, y0, x1, y1] = bounds(frames);
    let (w, h) = (x1 - x0, y1 - y0);
    let px = 900.0 / w.max(1e-9);
    let height = (h * px).clamp(120.0, 900.0);
    let mut s = String::new();
    s += &format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"900\" height=\"{height:.0}\" viewBox=\"{x0:.3} {:.3} {w:.3} {h:.3}\">\n",
        -y1
    );
    s += &format!(
        "<title>{title}</title>\n<rect x=\"{x0:.3}\" y=\"{:.3}\" width=\"{w:.3}\" height=\"{h:.3}\" fill=\"white\"/>\n",
        -y1
    );
    if view == View::Side {
        s += &format!(
            "<line x1=\"{x0:.3}\" y1=\"0\" x2=\"{x1:.3}\" y2=\"0\" stroke=\"#6a8f6a\" stroke-width=\"{:.4}\"/>\n",
            2.0 / px
        );
    }
    let draw = |s: &mut String, f: &[Stroke], color: &str, opacity: f64| {
        for k in f {
            s.push_str(&format!(
                "<line x1=\"{:.4}\" y1=\"{:.4}\" x2=\"{:.4}\" y2=\"{:.4}\" stroke=\"{color}\" stroke-opacity=\"{opacity}\" stroke-width=\"{:.4}\" stroke-linecap=\"round\"/>\n",
                k.a[0], -k.a[1], k.b[0], -k.b[1], 2.0 * k.radius
            ));
        }
    };
    for f in frames.iter().step_by(10) {
        draw(&mut s, f, "#999999", 0.15);
    }
    let total = frame_dt * frames.len() as f64;
    let n = frames.len().max(1) as f64;
    for (i, f) in frames.iter().enumerate() {
        let (t0, t1) = (i as f64 / n, (i + 1) as f64 / n);
        let (values, times) = if i == 0 {
            ("visible;hidden".to_string(), format!("0;{t1:.5}"))
        } else {
            (
                "hidden;visible;hidden".to_string(),
                format!("0;{t0:.5};{t1:.5}"),
            )
        };
        s += &format!(
            "<g visibility=\"hidden\"><animate attributeName=\"visibility\" calcMode=\"discrete\" values=\"{values}\" keyTimes=\"{times}\" dur=\"{total:.3}s\" repeatCount=\"indefinite\"/>\n"
        );
        draw(&mut s, f, "#c0703a", 1.0);
        s += "</g>\n";
    }
    s += "</svg>\n";
    std::fs::write(path, s).map_err(|source| Error::Io {
        path: path.into(),
        source,
    })
}

impl View {
    /// The view a task is drawn in: the Swimmer from above, the walkers from the side.
    pub fn for_task(task: TaskId) -> View {
        match task.robot() {
            Robot::Swimmer => View::Top,
            _ => View::Side,
        }
    }
}

/// The colours of a raster's palette indices: background, robot, ground line, metre ticks.
pub const PALETTE: [[u8; 3]; 4] = [
    [255, 255, 255],
    [192, 112, 58],
    [106, 143, 106],
    [210, 210, 210],
];

/// The mean of the capsules' axis midpoints along view axis `axis` (0: horizontal, 1: vertical).
fn centre(frame: &[Stroke], axis: usize) -> f64 {
    frame
        .iter()
        .map(|s| 0.5 * (s.a[axis] + s.b[axis]))
        .sum::<f64>()
        / frame.len().max(1) as f64
}

/// One frame's capsules as palette indices ([`PALETTE`]), `w × h` (both ≥ 1, checked by the
/// callers), row-major from the top row. The camera follows the capsules' mean x (the horizontal
/// scale is the vertical one); `y_range` is the world interval shown from bottom to top. The
/// side view draws the ground and a tick every metre, so that motion shows with a following
/// camera.
fn rasterize(frame: &[Stroke], view: View, y_range: [f64; 2], (w, h): (usize, usize)) -> Vec<u8> {
    let [y0, y1] = y_range;
    let (wf, hf) = (w as f64, h as f64);
    let px = hf / (y1 - y0).max(1e-9);
    let cx = centre(frame, 0);
    let to_px = |p: [f64; 2]| [(p[0] - cx) * px + wf / 2.0, hf - (p[1] - y0) * px];
    let mut buf = vec![0u8; w * h];
    if view == View::Side {
        let gy = (hf - (0.0 - y0) * px).round() as i64;
        for x in 0..w {
            let wx = (x as f64 - wf / 2.0) / px + cx;
            if (0..h as i64).contains(&gy) {
                buf[gy as usize * w + x] = 2;
            }
            if (wx - wx.round()).abs() * px < 1.0 {
                for y in (gy + 1).max(0)..(gy + 6).min(h as i64) {
                    buf[y as usize * w + x] = 3;
                }
            }
        }
    }
    for s in frame {
        let (a, b, r) = (to_px(s.a), to_px(s.b), s.radius * px);
        let (minx, maxx) = (
            (a[0].min(b[0]) - r).floor().max(0.0) as usize,
            (a[0].max(b[0]) + r).ceil().min(wf - 1.0).max(0.0) as usize,
        );
        let (miny, maxy) = (
            (a[1].min(b[1]) - r).floor().max(0.0) as usize,
            (a[1].max(b[1]) + r).ceil().min(hf - 1.0).max(0.0) as usize,
        );
        let d = [b[0] - a[0], b[1] - a[1]];
        let len2 = (d[0] * d[0] + d[1] * d[1]).max(1e-12);
        for y in miny..=maxy {
            for x in minx..=maxx {
                let p = [x as f64 + 0.5 - a[0], y as f64 + 0.5 - a[1]];
                let t = ((p[0] * d[0] + p[1] * d[1]) / len2).clamp(0.0, 1.0);
                let q = [p[0] - t * d[0], p[1] - t * d[1]];
                if q[0] * q[0] + q[1] * q[1] <= r * r {
                    buf[y * w + x] = 1;
                }
            }
        }
    }
    buf
}

/// The env's current state as an RGB image (`h × w × 3` bytes, row-major from the top row), what
/// Gymnasium's `render_mode="rgb_array"` returns: the task's [`View::for_task`], a camera that
/// follows the robot, a fixed vertical window (side view: 0.3 m below the ground to 1.2 m above
/// it; top view: 1.5 m centred on the robot) so that frames of an episode line up.
///
/// ```
/// use deepsafempc::env::{EnvConfig, MultiAgentEnv, TaskId};
/// use deepsafempc::viz::render::rgb_frame;
/// let mut env = MultiAgentEnv::new(&EnvConfig::new(TaskId::HalfCheetah2x3))?;
/// env.reset(Some(0));
/// let image = rgb_frame(&env, (160, 80))?;
/// assert_eq!(image.len(), 160 * 80 * 3);
/// assert!(image.chunks(3).any(|p| p != [255, 255, 255])); // the robot is drawn
/// # Ok::<(), deepsafempc::Error>(())
/// ```
pub fn rgb_frame(env: &MultiAgentEnv, (w, h): (usize, usize)) -> Result<Vec<u8>> {
    if !(1..=4096).contains(&w) || !(1..=4096).contains(&h) {
        return Err(Error::Config(format!(
            "a frame of {w} × {h} pixels: each side must be 1 to 4096"
        )));
    }
    let view = View::for_task(env.spec().id);
    let frame = snapshot(env, view);
    let y_range = match view {
        View::Side => [-0.3, 1.2],
        View::Top => {
            let cy = centre(&frame, 1);
            [cy - 0.75, cy + 0.75]
        }
    };
    let indices = rasterize(&frame, view, y_range, (w, h));
    Ok(indices
        .iter()
        .flat_map(|&i| PALETTE[usize::from(i)])
        .collect())
}

/// An animated GIF, 480 px wide, with the camera following the robot (feature `gif`).
#[cfg(feature = "gif")]
pub fn write_gif(path: &Path, frames: &[Vec<Stroke>], frame_dt: f64, view: View) -> Result<()> {
    let [_, y0, _, y1] = bounds(frames);
    let span_y = (y1 - y0).max(1.0);
    let (w, h) = (480u16, 240u16);
    let file = std::fs::File::create(path).map_err(|source| Error::Io {
        path: path.into(),
        source,
    })?;
    let palette: Vec<u8> = PALETTE.iter().flatten().copied().collect();
    let mut enc = gif::Encoder::new(std::io::BufWriter::new(file), w, h, &palette)
        .map_err(|e| gif_error(path, e))?;
    enc.set_repeat(gif::Repeat::Infinite)
        .map_err(|e| gif_error(path, e))?;
    let delay = ((frame_dt * 100.0).round() as u16).max(2);
    for f in frames {
        let buf = rasterize(f, view, [y0, y0 + span_y], (usize::from(w), usize::from(h)));
        let mut frame = gif::Frame::from_indexed_pixels(w, h, buf, None);
        frame.delay = delay;
        enc.write_frame(&frame).map_err(|e| gif_error(path, e))?;
    }
    let mut inner = enc.into_inner().map_err(|e| gif_error(path, e))?;
    inner.flush().map_err(|source| Error::Io {
        path: path.into(),
        source,
    })
}

#[cfg(feature = "gif")]
fn gif_error(path: &Path, e: gif::EncodingError) -> Error {
    Error::Render {
        path: path.into(),
        message: format!("GIF encoding: {e}"),
    }
}
