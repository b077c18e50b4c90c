use deepsafempc::env::*;
use deepsafempc::reference::ReferenceRun;
use deepsafempc::render::{snapshot, View};
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let task: TaskId = args[1].parse().unwrap();
    let r = ReferenceRun::load(&args[2]).unwrap();
    let k: usize = args[3].parse().unwrap();
    let mut env = MultiAgentEnv::new(&EnvConfig::new(task)).unwrap();
    for (name, q, v) in [("mujoco", r.steps.qpos[k].clone(), r.steps.qvel[k].clone())] {
        env.reset_to(&q, &v).unwrap();
        let s = snapshot(&env, View::Side);
        let lows: Vec<f64> = s.iter().map(|st| st.a[1].min(st.b[1]) - st.radius).collect();
        println!("{name} step {k}: lowest geom points {:?}", lows.iter().map(|x| (x*1e4).round()/1e4).collect::<Vec<_>>());
    }
    // and ours after replay
    let steps = deepsafempc::rollout::replay(&mut env, &r.init.qpos, &r.init.qvel, &r.actions[..=k]).unwrap();
    let _ = steps;
    let s = snapshot(&env, View::Side);
    let lows: Vec<f64> = s.iter().map(|st| st.a[1].min(st.b[1]) - st.radius).collect();
    println!("ours   step {k}: lowest geom points {:?}", lows.iter().map(|x| (x*1e4).round()/1e4).collect::<Vec<_>>());
}
