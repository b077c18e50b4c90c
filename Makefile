# deepsafempc — common tasks. Everything is plain cargo underneath.

.PHONY: run test bench bench-cli fidelity lint fmt assets render clean

run:            ## every task for one episode: scripted gait and random actions
	cargo run --release

test:           ## the full test suite (needs ../shared/refdata or DEEPSAFEMPC_REFDATA)
	cargo test

bench:          ## criterion benchmarks (control steps/s per task, single and vector env)
	cargo bench --bench env_step

bench-cli:      ## the same figures from the CLI, as JSON
	cargo run --release -- bench --json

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
