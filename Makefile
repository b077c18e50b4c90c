# deepsafempc — common tasks. Everything is plain cargo underneath.

.PHONY: refdata publish-check crosscheck-seeds help slurm-test k8s-validate sweep-headline report-headline run run-all demo test bench bench-cli bench-train speed-before-after bench-mpc mpc-table predictor-table mujoco-results bench-train-backends predictors fidelity lint fmt assets render clean mujoco train policies shielded-policies ship-protocol sweep-safe-return docs python python-test python-bench python-side-by-side python-shield-on-mamujoco tables results

# The CLI profile of the Slurm and Kubernetes checks: `release` (fat LTO) by default; CI passes
# `python` (release with thin LTO), whose optimised dependencies the Python wheel's build reuses.
CLI_PROFILE ?= release
CLI_BIN = target/$(CLI_PROFILE)/deepsafempc

help:           ## this list
	@grep -E '^[a-z-]+:.*##' Makefile | sed 's/:[^#]*##/ —/'

run:            ## DeepSafeMPC end to end on HalfCheetah 2x3 (~1 min): report in out/run/halfcheetah-2x3/
	cargo run --release

run-all:        ## the same pipeline on all three tasks
	cargo run --release -- run --task all

demo:           ## every task for one episode: scripted gait, random actions, shipped policy
	cargo run --release -- demo

test:           ## the full test suite (reference data: assets/refdata, or DEEPSAFEMPC_REFDATA)
	cargo test

bench:          ## criterion benchmarks (control steps/s per task, single and vector env)
	cargo bench --bench env_step

bench-cli:      ## the same figures from the CLI, as JSON
	cargo run --release -- bench --json

bench-mpc:      ## MPC time per control step (T = 1, 3, 10 per task) and predictor training on 1e5 transitions
	cargo run --release -- bench-mpc
	cargo bench --bench mpc_step

mpc-table:      ## the JSON of the book's MPC comparison tables (every shipped policy, filter off/on/paper, learned/simulator; Rapier, then the MuJoCo backend; ~10 min)
	$(MAKE) mujoco && cargo build --release --features mujoco
	tools/mpc_table.sh 10 3 50000
	BACKEND=mujoco tools/mpc_table.sh 10 3 50000

predictor-table: ## the JSON of the book's predictor table (each shipped predictor on 10 fresh filter-on episodes; ~3 min)
	$(MAKE) mujoco && cargo build --release --features mujoco
	tools/predictor_table.sh 10 60000

mujoco-results: ## the JSON of the tables that compare with MuJoCo 3.17 live (--features mujoco): crosscheck seeds 0-2 (~1 min) and 0-29 (~3 min), backend transfer (~2 min), soak (~10 min)
	$(MAKE) mujoco && cargo build --release --features mujoco
	for s in 0 1 2; do target/release/deepsafempc crosscheck --seed $$s --json > docs/results/crosscheck-seed$$s.json; done
	$(MAKE) crosscheck-seeds
	tools/transfer_evals.sh
	target/release/deepsafempc soak --json > docs/results/soak.json

crosscheck-seeds: ## pointwise agreement with MuJoCo 3.17 live on 30 fresh seeds (noisy reset, random actions) of this build (~3 min; --features mujoco)
	$(MAKE) mujoco && cargo build --release --features mujoco
	tools/crosscheck_seeds.py --build "$$(git rev-parse --short HEAD)=target/release/deepsafempc" --seeds 0-29

bench-train:    ## MAPPO training throughput end to end (env steps/s incl. learning), per task
	cargo run --release -- bench-train

BEFORE ?= HEAD~1
speed-before-after: ## wall clock of real train runs at $(BEFORE) and at the checkout, alternating (about 15 min)
	rm -rf target/before-worktree && git worktree add --detach target/before-worktree $(BEFORE)
	cd target/before-worktree && CARGO_TARGET_DIR=$(CURDIR)/target/before cargo build --release
	cargo build --release
	python3 tools/speed_before_after.py --before target/before/release/deepsafempc \
	  --before-rev $$(git rev-parse --short $(BEFORE)) --after target/release/deepsafempc \
	  --after-rev $$(git rev-parse --short HEAD) --out docs/results/speed
	git worktree remove --force target/before-worktree
	python3 tools/tables.py --write README.md docs/src/speed.md

train:          ## MAPPO on HalfCheetah 2x3, 1e7 steps (TASK=..., STEPS=..., SEED=...)
	cargo run --release -- train --task $(or $(TASK),halfcheetah-2x3) --steps $(or $(STEPS),10000000) --seed $(or $(SEED),0)

policies:       ## retrain and re-ship the policies exactly as the book lists them (hours; needs make mujoco)
	cargo run --release -- train --task halfcheetah-2x3 --steps 10000000 --seed 0 --out out/train/halfcheetah-2x3-seed0
	cargo run --release -- train --task ant-2x4 --steps 10000000 --seed 0 --out out/train/ant-2x4-seed0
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

shielded-policies: ## retrain and re-ship the policies trained through the shield (hours)
	cargo run --release -- train --task halfcheetah-2x3 --shield --steps 3600000 --seed 0 --out out/train/halfcheetah-2x3-shield-seed0
	tools/ship_shielded.sh out/train/halfcheetah-2x3-shield-seed0 halfcheetah-2x3 '{"horizon": 1, "budget_margin_fraction": 0.01}'
	cargo run --release -- train --task swimmer-2x1 --shield --shield-settings tools/shield/swimmer-training-filter.json --correction-penalty 0.05 --steps 5000000 --seed 0 --out out/train/swimmer-2x1-shield-seed0
	tools/ship_shielded.sh out/train/swimmer-2x1-shield-seed0 swimmer-2x1 '{"horizon": 2, "margin_fraction": 0.4, "budget_margin_fraction": 0.15}'
	cargo run --release -- train --task ant-2x4 --shield --steps 6300000 --seed 0 --out out/train/ant-2x4-shield-seed0
	tools/ship_shielded.sh out/train/ant-2x4-shield-seed0 ant-2x4 '{"horizon": 1, "budget_margin_fraction": 0.02, "optimise_safe_plans": true, "reward_weight": 0.5}'

ship-protocol:  ## after the protocol's shielded sweep: ship each task's seed-0 run trained through the shield, with its deployment filter (tools/ship_protocol.sh)
	tools/ship_protocol.sh out/sweeps/protocol-shielded

slurm-test:     ## a real single-node Slurm (Debian's slurm-wlm + munge): a small sweep there and locally, compared bit for bit (root; ~3 min)
	cargo build --profile $(CLI_PROFILE) --bin deepsafempc
	DEEPSAFEMPC_BIN=$(CLI_BIN) tools/slurm_test.sh examples/sweeps/slurm-test.json

k8s-validate:   ## the Kubernetes Indexed Job manifest against the API schema (kubernetes-validate from PyPI, offline schemas)
	cargo build --profile $(CLI_PROFILE) --bin deepsafempc
	python3 -m pip install -q kubernetes-validate==1.37.0
	$(CLI_BIN) sweep emit examples/sweeps/slurm-test.json --k8s --out out/k8s-validate
	kubernetes-validate --strict out/k8s-validate/sweep-job.yaml

predictors: ## refit the shipped Rapier MAPPO policies' predictors by their recipes (minutes each; writes into assets/policies/)
	cargo build --release
	for t in halfcheetah-2x3 swimmer-2x1; do \
	  target/release/deepsafempc predictor fit --task $$t --policy assets/policies/$$t --perturbed-episodes 32 \
	    --config assets/policies/predictor_config.json --out assets/policies/$$t || exit 1; done
	target/release/deepsafempc predictor fit --task ant-2x4 --policy assets/policies/ant-2x4 --perturbed-episodes 64 \
	  --rounds 1 --filter-episodes 6 --config assets/policies/ant-2x4/predictor_config.json --out assets/policies/ant-2x4

sweep-safe-return: ## the safe-return comparison: 3 tasks x 5 seeds x {MAPPO-Lagrangian, MAPPO + filter, MAPPO through the shield + filter} + MAPPO-Lagrangian at its tuned limit on HalfCheetah + the Ant through T = 2 shields at margins 0.1 and 0.15, 60 jobs (many hours on 2 cores; resumes)
	cargo build --release
	target/release/deepsafempc sweep run examples/sweeps/safe-return.json --jobs 1
	target/release/deepsafempc report out/sweeps/safe-return --out docs/src/results/safe-return

sweep-headline: ## the book's multi-seed headline table: 22 jobs (HalfCheetah 5 seeds, Swimmer and Ant 3), ~25 min on 2 cores
	cargo build --release
	target/release/deepsafempc sweep run examples/sweeps/headline.json --jobs 2
	target/release/deepsafempc report out/sweeps/headline --out docs/src/results/sweep-headline

docs:           ## check the tables against their JSON and the links, then build the book into docs/book (needs cargo install mdbook)
	tools/tables.py --check README.md docs/src/*.md
	tools/check_links.py
	mdbook build docs

python:         ## build the Python wheel (maturin) into target/wheels and install it into .venv with its test tools
	test -x .venv/bin/python || python3 -m venv .venv
	.venv/bin/pip install -q "maturin>=1.16,<2" "pytest>=7" "pettingzoo>=1.24" "gymnasium>=0.28" numpy "mypy>=1.18"
	rm -rf python/pysrc/deepsafempc/policies
	rm -f target/wheels/deepsafempc-*.whl   # one wheel to install, whatever built wheels before (pip install ./python leaves its own)
	.venv/bin/maturin build -m python/Cargo.toml --out target/wheels
	.venv/bin/pip install -q --force-reinstall --no-deps target/wheels/deepsafempc-*.whl

publish-check:  ## the crate as crates.io would take it: package (what `include` lists) and build it alone
	cargo publish --dry-run --allow-dirty

python-test: python ## the Python package's tests: PettingZoo's and Gymnasium's own API checks, seeding, the shield
	cd python/tests && ../../.venv/bin/python -m pytest -q

python-bench:   ## Python throughput against Gymnasium-Robotics' MaMuJoCo (installs gymnasium-robotics 1.4.2)
	.venv/bin/pip install -q "gymnasium-robotics==1.4.2"
	.venv/bin/python python/bench.py --task ant-2x4 --json docs/results/python-bench.json
	.venv/bin/python python/bench.py --task halfcheetah-2x3 --json docs/results/python-bench-halfcheetah.json

python-side-by-side: python ## beside MaMuJoCo 1.2.2 / mujoco 2.3.3 and 1.4.2 / current mujoco, then a MuJoCo 3.17 replay (three venvs from PyPI)
	.venv/bin/pip install -q "gymnasium-robotics==1.4.2"
	test -x .venv-paper/bin/python || python3 -m venv .venv-paper
	.venv-paper/bin/pip install -q "gymnasium-robotics==1.2.2" "mujoco==2.3.3" "gymnasium==0.28.1" "pettingzoo==1.24.3" "numpy==1.23.5"
	.venv-paper/bin/pip install -q --force-reinstall --no-deps target/wheels/deepsafempc-*.whl
	test -x .venv-mj317/bin/python || python3 -m venv .venv-mj317
	.venv-mj317/bin/pip install -q "mujoco==3.17.0" numpy
	.venv-paper/bin/python python/side_by_side.py --json docs/results/mamujoco-side-by-side-paper-stack.json --dump target/side-by-side-paper.json
	.venv/bin/python python/side_by_side.py --json docs/results/mamujoco-side-by-side.json --dump target/side-by-side-current.json
	.venv-mj317/bin/python python/replay_mujoco.py target/side-by-side-paper.json --json docs/results/mujoco317-replay-of-paper-stack.json
	.venv-mj317/bin/python python/replay_mujoco.py target/side-by-side-current.json --json docs/results/mujoco317-replay-of-current-stack.json
	tools/tables.py --write docs/src/python.md

python-shield-on-mamujoco: python ## the shipped shielded policies and their Shield on MaMuJoCo 1.2.2 / mujoco 2.3.3's own parallel_env, with and without the shield (~1 min)
	test -x .venv-paper/bin/python || python3 -m venv .venv-paper
	.venv-paper/bin/pip install -q "gymnasium-robotics==1.2.2" "mujoco==2.3.3" "gymnasium==0.28.1" "pettingzoo==1.24.3" "numpy==1.23.5"
	.venv-paper/bin/pip install -q --force-reinstall --no-deps target/wheels/deepsafempc-*.whl
	.venv-paper/bin/python python/shield_on_mamujoco.py --json docs/results/shield-on-mamujoco.json
	tools/tables.py --write docs/src/python.md

results:       ## re-measure the JSON the generated tables render, then render them (about 50 min on 2 cores: fidelity with ensembles ~3, benches ~5, MPC and predictor tables ~15, mujoco-results ~15, Python ~5)
	cargo run --release -- tasks --json > docs/results/tasks.json
	cargo run --release -- fidelity --ensemble --json > docs/results/fidelity.json
	cargo run --release -- bench --repeat 5 --json > docs/results/bench.json
	cargo run --release -- bench-mpc --train-rows 0 --move-blocking 1,2,7 --json > docs/results/bench-mpc.json
	cargo run --release -- bench-mpc --task halfcheetah-2x3 --horizons 1 --json > docs/results/bench-predictor-fit.json
	cargo run --release -- bench-train --iterations 3 --json > docs/results/bench-train.json
	cargo run --release -- bench-train --shield --iterations 3 --json > docs/results/bench-train-shield.json
	$(MAKE) mujoco && cargo run --release --features mujoco -- bench --compare-mujoco --repeat 5 --json > docs/results/bench-mujoco.json
	$(MAKE) bench-train-backends mpc-table predictor-table mujoco-results
	$(MAKE) python-bench python-side-by-side python-shield-on-mamujoco
	$(MAKE) tables

bench-train-backends: ## training speed on Rapier (plain, --shield) and the MuJoCo backend, one after the other on this machine (~5 min)
	$(MAKE) mujoco && cargo build --release --features mujoco
	mkdir -p docs/results/bench-train-backends
	target/release/deepsafempc bench-train --iterations 3 --json > docs/results/bench-train-backends/rapier.json
	target/release/deepsafempc bench-train --shield --iterations 3 --json > docs/results/bench-train-backends/rapier-shield.json
	target/release/deepsafempc bench-train --backend mujoco --iterations 3 --json > docs/results/bench-train-backends/mujoco.json

tables:         ## re-render every generated table and the CLI reference from committed data and the clap definitions
	tools/tables.py --write README.md docs/src/*.md
	cargo run --release -- cli-reference > docs/src/cli-reference.md

fidelity:       ## Rapier vs MuJoCo tables, ensembles included
	cargo run --release -- fidelity --ensemble

lint:           ## formatting and clippy, as CI runs them
	cargo fmt --check
	cargo clippy --all-targets -- -D warnings

fmt:
	cargo fmt

refdata:        ## regenerate the suite's reference data (tools/refgen: mujoco 2.3.3 and 3.17.0 venvs) and pack it into assets/refdata
	test -x .venv-paper/bin/python || python3 -m venv .venv-paper
	.venv-paper/bin/pip install -q "gymnasium-robotics==1.2.2" "mujoco==2.3.3" "gymnasium==0.28.1" "pettingzoo==1.24.3" "numpy==1.23.5"
	test -x .venv-mj317/bin/python || python3 -m venv .venv-mj317
	.venv-mj317/bin/pip install -q "mujoco==3.17.0" numpy
	cd tools/refgen && ../../.venv-paper/bin/python local_mjcf.py && ../../.venv-paper/bin/python sg_info.py
	cd tools/refgen && ../../.venv-mj317/bin/python gen_317.py && ../../.venv-mj317/bin/python gen_compiled.py && ../../.venv-mj317/bin/python gen_ensemble.py && ../../.venv-mj317/bin/python gen_pgs.py
	tools/pack_refdata.sh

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
