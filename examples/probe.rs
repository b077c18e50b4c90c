use std::sync::Arc;
use deepsafempc::physics::*;
use deepsafempc::reference::ReferenceRun;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let (asset, refp, n) = (&args[1], &args[2], args[3].parse::<usize>().unwrap());
    let sub: Option<usize> = args.get(4).map(|s| s.parse().unwrap());
    let model = Arc::new(RobotModel::load_sidecar(asset).unwrap());
    let mut b = RapierBackend::new(model.clone(), &RapierSettings { substeps: sub, integrator: None }).unwrap();
    let r = ReferenceRun::load(refp).unwrap();
    b.set_state(&r.init.qpos, &r.init.qvel).unwrap();
    let mut q = vec![0.0; model.nq()]; let mut v = vec![0.0; model.nv()];
    let mut maxerr = 0.0f64;
    let t0 = std::time::Instant::now();
    for k in 0..n.min(r.actions.len()) {
        b.step(&r.actions[k]);
        b.get_state(&mut q, &mut v);
        let e = q.iter().zip(&r.steps.qpos[k]).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        maxerr = maxerr.max(e);
        if e > 1e-4 || k == n - 1 {
            println!("{k}: err {e:.4} max {maxerr:.4}\n  ours {:?}\n  ref  {:?}", q.iter().map(|x| (x * 1e4).round() / 1e4).collect::<Vec<_>>(), r.steps.qpos[k]);
        }
    }
    println!("elapsed {:?} per ctrl step {:?}", t0.elapsed(), t0.elapsed() / n as u32);
}
