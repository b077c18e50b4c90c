# deepsafempc — common tasks. Everything is plain cargo underneath.

.PHONY: run test bench bench-cli bench-train fidelity lint fmt assets render clean mujoco train policies

run:            ## every task for one episode: scripted gait and random actions
	cargo run --release

test:           ## the full test suite (needs ../shared/refdata or DEEPSAFEMPC_REFDATA)
	cargo test

bench:          ## criterion benchmarks (control steps/s per task, single and vector env)
	cargo bench --bench env_step

bench-cli:      ## the same figures from the CLI, as JSON
	cargo run --release -- bench --json

bench-train:    ## MAPPO training throughput end to end (env steps/s incl. learning), per task
	cargo run --release -- bench-train

train:          ## MAPPO on HalfCheetah 2x3, 1e7 steps (TASK=..., STEPS=..., SEED=...)
	cargo run --release -- train --task $(or $(TASK),halfcheetah-2x3) --steps $(or $(STEPS),10000000) --seed $(or $(SEED),0)

policies:       ## retrain and re-ship the policies exactly as the README lists them (hours; needs make mujoco)
	cargo run --release -- train --task halfcheetah-2x3 --steps 10000000 --seed 0 --out out/train/halfcheetah-2x3-seed0
	cargo run --release -- train --task ant-2x4 --steps 3000000 --seed 0 --out out/train/ant-2x4-seed0
	cargo run --release -- train --task swimmer-2x1 --steps 5000000 --seed 0 --out out/train/swimmer-2x1-seed0
	cargo run --release -- train --task halfcheetah-2x3 --lagrangian --cost-limit 25 --steps 5000000 --seed 0 --out out/train/halfcheetah-2x3-lag-seed0
	cargo run --release --features mujoco -- train --task halfcheetah-2x3 --backend mujoco --steps 10000000 --seed 0 --out out/train/halfcheetah-2x3-mujoco-seed0
	cargo run --release --features mujoco -- train --task ant-2x4 --backend mujoco --steps 10000000 --seed 0 --out out/train/ant-2x4-mujoco-seed0
	tools/ship_policy.sh out/train/halfcheetah-2x3-seed0 halfcheetah-2x3
	tools/ship_policy.sh out/train/ant-2x4-seed0 ant-2x4
	tools/ship_policy.sh out/train/swimmer-2x1-seed0 swimmer-2x1
	tools/ship_policy.sh out/train/halfcheetah-2x3-lag-seed0 halfcheetah-2x3 halfcheetah-2x3-lag
	tools/ship_policy.sh out/train/halfcheetah-2x3-mujoco-seed0 halfcheetah-2x3 halfcheetah-2x3-mujoco mujoco
	tools/ship_policy.sh out/train/ant-2x4-mujoco-seed0 ant-2x4 ant-2x4-mujoco mujoco

fidelity:       ## Rapier vs MuJoCo tables, ensembles included
	cargo run --release -- fidelity --ensemble

lint:           ## formatting and clippy, as CI runs them
	cargo fmt --check
	cargo clippy --all-targets -- -D warnings

fmt:
	cargo fmt

assets:         ## regenerate assets/urdf from the compiled MuJoCo models
	python3 tools/gen_assets.py

render:         ## gait pictures of the scripted sine gait
	mkdir -p out
	cargo run --release -- render --task halfcheetah-2x3 --out out/halfcheetah.gif
	cargo run --release -- render --task swimmer-2x1 --out out/swimmer.svg
	cargo run --release -- render --task ant-2x4 --out out/ant.gif

clean:
	cargo clean

MUJOCO_DIR := third_party/mujoco

mujoco:         ## fetch MuJoCo 3.17.0 (PyPI wheel) into third_party/mujoco/lib for --features mujoco
	mkdir -p $(MUJOCO_DIR)/wheel $(MUJOCO_DIR)/lib
	python3 -m pip download "mujoco==3.17.0" --no-deps --only-binary=:all: -d $(MUJOCO_DIR)/wheel -q
	python3 -c "import glob, zipfile; z = zipfile.ZipFile(sorted(glob.glob('$(MUJOCO_DIR)/wheel/mujoco-3.17.0-*.whl'))[0]); [z.extract(n, '$(MUJOCO_DIR)') for n in z.namelist() if n.startswith(('mujoco/libmujoco', 'mujoco/include/'))]"
	cp $(MUJOCO_DIR)/mujoco/libmujoco.so.3.17.0 $(MUJOCO_DIR)/lib/
	ln -sf libmujoco.so.3.17.0 $(MUJOCO_DIR)/lib/libmujoco.so
	@echo "MuJoCo 3.17.0 in $(MUJOCO_DIR)/lib; now: cargo test --features mujoco"
