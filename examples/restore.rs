use deepsafempc::env::*;
fn main() {
    let task: TaskId = std::env::args().nth(1).unwrap().parse().unwrap();
    let mk = || MultiAgentEnv::new(&EnvConfig::new(task)).unwrap();
    let mut a = mk();
    a.reset(Some(11));
    let act: Vec<Vec<f64>> = a.action_dims().iter().map(|&d| vec![0.3; d]).collect();
    for _ in 0..20 { a.step(&act).unwrap(); }
    let (q, v) = a.get_state();
    let mut b = mk(); b.reset(Some(1)); b.set_state(&q, &v).unwrap();
    let (q2, v2) = b.get_state();
    println!("roundtrip max diff {:e}", q.iter().zip(&q2).chain(v.iter().zip(&v2)).map(|(x,y)| (x-y).abs()).fold(0.0, f64::max));
    let mut c = mk(); c.reset(Some(2)); c.set_state(&q, &v).unwrap();
    for k in 0..3 {
        let sc = c.step(&act).unwrap(); println!("c reward {}", sc.reward);
        let sa = a.step(&act).unwrap(); let sb = b.step(&act).unwrap();
        let (qa, va) = a.get_state(); let (qb, vb) = b.get_state();
        println!("{k}: reward {} vs {}  state diff {:e}", sa.reward, sb.reward, qa.iter().zip(&qb).chain(va.iter().zip(&vb)).map(|(x,y)| (x-y).abs()).fold(0.0, f64::max));
    }
}
#[allow(dead_code)]
fn unused() {}
