# mprrl-kit: the pipeline 01 -> 05 as file targets, so `make` reruns only what is stale.
#   make all       full reproduction on the default profile (both cores), both domains (peg, then maze)
#   make smoke     the same chain on the smoke profile (artifacts_smoke/<domain>/), each case's RL runs in one
#                  process; ends with each domain's results.md, its gate count and the wall time
#   make test      unit + integration + end-to-end smoke tests (what CI runs)
#   make bench     simulation and SAC-update speed, and the SB3 peer script on tiny settings
#   make peer      SB3's SAC (defaults) on the registered peg env, rl.seeds seeds of PEER_CASE (both cores)
#   make demos | skills | discriminator | gates | rl | plots    one stage (and what it needs)
#   make rl        reruns only the runs whose fingerprint differs from the run store's (results/<domain>/runs,
#                  committed): a stored run with today's fingerprint is copied into artifacts/ and skipped, so a
#                  grid can be finished over several sittings or machines (the models are made first: the
#                  fingerprint hashes them)
#                  Every pipeline goal first restores the committed input store (results/<domain>/inputs: demos,
#                  models, discriminators, gate tables) into artifacts/, and stages 01-03b save each folder they finish
#   make rl RUNNER=ray [RAY_ADDRESS=host:port]   the RL runs as Ray tasks, on this machine or a cluster
#                  (installs requirements-cluster.txt; see README "Running on a cluster")
# Choose a domain with DOMAIN=maze (default: `all` and `smoke` run every domain the profile runs, a single
# stage runs params.yaml's `domain`), a profile with PROFILE=smoke, extra dotted overrides with ARGS="seed=3".
# VERBOSE=1: each stage prints its whole resolved config (else one line names the config.yaml it saved).
# Every target installs .venv from requirements.txt first when it is missing or older than the file, and the
# kit itself in editable mode (pyproject.toml), so its gymnasium ids work from any directory.

PYTHON  ?= python3
comma   := ,
VENV    := .venv
PY      := $(VENV)/bin/python
STAMP   := $(VENV)/.installed
PROFILE ?= default
ARGS    ?=
JOBS    ?= 2
RUNNER  ?= make
RAY_ADDRESS ?=
RL_LAUNCH ?= run
CLUSTER := $(VENV)/.cluster-installed
PEER_CASE ?= hexagon
DOMAIN  ?=
export OMP_NUM_THREADS := 1
export MKL_NUM_THREADS := 1

.PHONY: all smoke test bench peer venv pipeline demos skills discriminator gates rl plots clean clean-smoke \
        stage-pipeline stage-demos stage-skills stage-discriminator stage-gates stage-rl stage-peer

# `all` and `smoke`: the pipeline once per domain, one domain after the other (each on both cores).
# Both end with the summary: each domain's results.md, how many of its gates hold, the wall time.
all: $(STAMP)
	@started=$$(date +%s); domains="$(RUN_DOMAINS)"; for d in $$domains; do \
	  $(MAKE) --no-print-directory -j$(JOBS) pipeline PROFILE=$(PROFILE) DOMAIN=$$d || exit $$?; done; \
	$(PY) -m mprrl.tools.summary --profile $(PROFILE) --domains $$domains --started $$started $(ARGS)

# A smoke run's RL runs take seconds, less than a launch's imports: one process per case (RL_LAUNCH=case).
smoke: $(STAMP)
	$(MAKE) --no-print-directory all PROFILE=smoke RL_LAUNCH=case

# The suite on JOBS workers, a test file per worker at a time (its fixtures, e.g. a Ray cluster, made once);
# its tests are mostly single-threaded stage runs. `pytest tests` runs it in one process.
test: $(STAMP) $(CLUSTER)
	$(PY) -m pytest -q -n $(JOBS) --dist loadfile tests

# Each speed twice: under the pinned CPU numerics (the default) and the libraries' own (native) choice.
bench: $(STAMP) $(VENV)/.bench-installed
	$(PY) bench/bench_sim.py
	MPRRL_NUMERICS=native $(PY) bench/bench_sim.py
	$(PY) bench/bench_sac.py
	MPRRL_NUMERICS=native $(PY) bench/bench_sac.py
	$(PY) -m pytest -q tests/test_peer.py

venv: $(STAMP)

$(STAMP): requirements.txt pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements.txt
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps -e .
	touch $@

$(CLUSTER): requirements-cluster.txt $(STAMP)
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements-cluster.txt
	touch $@

$(VENV)/.bench-installed: bench/requirements-bench.txt $(STAMP)
	$(PY) -m pip install --quiet --disable-pip-version-check -r bench/requirements-bench.txt
	touch $@

# ---- the pipeline (evaluated once .venv exists, so the paths come from params.yaml) -------------
CFG_ARGS := $(if $(DOMAIN),domain=$(DOMAIN)) $(ARGS)
ifneq ($(wildcard $(PY)),)
# One call (the config's imports only, ~0.3 s): the resolved domain, artifacts and results folders, the cases with
# skill models, the RL runs as <case>/<method>/seed<k>, and the domains the profile runs.
RESOLVED := $(shell $(PY) -c 'from mprrl.config import grid_runs, load, model_cases, profile_domains; \
              c = load("$(PROFILE)", "$(CFG_ARGS)".split()); \
              print(c.domain, c.artifacts_dir, c.results_dir, ",".join(model_cases(c)), \
                    ",".join(f"{case}/{m}/seed{k}" for case, m, k in grid_runs(c)), \
                    *profile_domains("$(PROFILE)"))' 2>/dev/null)
D       := $(word 1,$(RESOLVED))
ART     := $(word 2,$(RESOLVED))
RESULTS := $(word 3,$(RESOLVED))
MODEL_CASES := $(subst $(comma), ,$(word 4,$(RESOLVED)))
RUNS    := $(subst $(comma), ,$(word 5,$(RESOLVED)))
DOMAINS := $(wordlist 6,99,$(RESOLVED))
# A config that does not resolve (DOMAIN=<unknown>, a bad override) stops every pipeline goal here with the
# config error: with no artifacts folder its targets would be /gates.md, /skills/metrics.csv, ...
ifeq ($(strip $(RESOLVED)),)
ifneq ($(filter all smoke pipeline demos skills discriminator gates rl plots peer stage-% %.csv %.md %.json %.txt,\
                $(or $(MAKECMDGOALS),all)),)
$(error config error (PROFILE=$(PROFILE) $(strip $(CFG_ARGS))): $(shell $(PY) -c 'from mprrl.config import load; \
          load("$(PROFILE)", "$(CFG_ARGS)".split())' 2>&1 | tail -1 | sed 's/^mprrl.infra.config.ConfigError: //'))
endif
endif
ifneq ($(filter stage-peer,$(MAKECMDGOALS)),)
PEER_SEEDS := $(shell $(PY) -c 'from mprrl.config import load; \
                print(*range(load("$(PROFILE)", "$(CFG_ARGS)".split()).rl.seeds))' 2>/dev/null)
endif
endif
STAGE_ARGS := --profile $(PROFILE) $(CFG_ARGS) $(if $(VERBOSE),--verbose)
# The domains `all` runs; where .venv was made by this very make, params.yaml is read once it exists.
RUN_DOMAINS = $(or $(DOMAIN),$(DOMAINS),$$($(PY) -c 'from mprrl.config import profile_domains as d; \
                                                      print(*d("$(PROFILE)"))'))
# What each stage's code depends on (a change reruns that stage and everything after it; a stage itself
# skips what its fingerprint says is up to date, so a change elsewhere in the domain costs only a start).
SIM_CODE   := mprrl/infra/config.py mprrl/infra/artifacts.py mprrl/infra/numerics.py mprrl/domains/__init__.py $(wildcard mprrl/domains/$(D)/*.py) \
              $(wildcard mprrl/domains/$(D)/assets/*) params.yaml
NET_CODE   := mprrl/infra/config.py mprrl/infra/artifacts.py mprrl/infra/numerics.py mprrl/learners/nets.py mprrl/learners/demo_data.py params.yaml

DEMOS   := $(ART)/demos/summary.csv
SKILLS  := $(ART)/skills/metrics.csv
SKILL_CASES := $(foreach c,$(MODEL_CASES),$(ART)/skills/$(c)/fingerprint.txt)
DISC    := $(ART)/discriminator/metrics.csv
# Stage 03b's target is a stamp under artifacts/, not the committed gates.md: in a fresh clone gates.md is newer
# than the restored models, and the tables stage 04 reads from artifacts/<domain>/gates/ would never be made.
GATES   := $(ART)/gates/done
RL_RUNS := $(foreach run,$(RUNS),$(ART)/rl/$(run)/summary.json)
PLOTS   := $(RESULTS)/results.md
PEER_RUNS := $(foreach k,$(PEER_SEEDS),$(ART)/peer/$(PEER_CASE)/sb3_sac/seed$(k)/summary.json)

# The input store (mprrl/infra/input_store.py, $(RESULTS)/inputs, committed): each goal first restores the stored demos,
# models, discriminators and gate tables that artifacts/ lacks (a stage still skips one only where its own
# fingerprint agrees), and stages 01-03b save each folder they finish, so a sitting cut off mid-stage keeps every
# finished model. The restore is a line of its own: a line with $(MAKE) in it runs even under `make -n`, which must
# write nothing.
INPUTS = $(PY) -m mprrl.tools.inputs $(1) $(STAGE_ARGS)

# Each goal installs .venv, then asks a sub-make for its files by name (stage-<goal>): on a fresh clone this make
# parsed before .venv existed, so its file lists are empty; the sub-make reads them from params.yaml.
pipeline demos skills discriminator gates: $(STAMP)
	$(call INPUTS,restore)
	$(MAKE) --no-print-directory -j$(JOBS) stage-$@
ifeq ($(RUNNER),ray)
rl: $(STAMP) $(CLUSTER)
	$(call INPUTS,restore)
	$(MAKE) --no-print-directory -j$(JOBS) stage-skills stage-discriminator stage-gates
	$(PY) 04_train_mprrl.py $(STAGE_ARGS) --launcher ray $(if $(RAY_ADDRESS),--address $(RAY_ADDRESS))
else
rl: $(STAMP)
	$(call INPUTS,restore)
	$(MAKE) --no-print-directory -j$(JOBS) stage-rl
endif
stage-pipeline: $(PLOTS)
stage-demos: $(DEMOS)
stage-skills: $(SKILLS)
stage-discriminator: $(DISC)
stage-gates: $(GATES)
stage-rl: $(RL_RUNS)
stage-peer: $(PEER_RUNS)
# Stage 05 alone: it reads each run from the run store where it is there, else from artifacts_dir, so a clone
# with a committed store rebuilds the tables and curves without rerunning anything.
plots: $(STAMP)
	$(call INPUTS,restore)
	$(PY) 05_eval_plots.py $(STAGE_ARGS)
peer: $(STAMP) $(VENV)/.bench-installed ; $(MAKE) --no-print-directory -j$(JOBS) stage-peer

$(DEMOS): 01_collect_demos.py $(SIM_CODE)
	$(PY) 01_collect_demos.py $(STAGE_ARGS)
	$(call INPUTS,save)

# Stage 02 one case at a time (its model and its target's oracle), so `make -j2` trains two at once; then the
# table of every model (the stage finds them all up to date and only writes skills/metrics.csv).
$(ART)/skills/%/fingerprint.txt: 02_train_vae_priors.py $(DEMOS) $(NET_CODE) mprrl/learners/skill_fit.py
	$(PY) 02_train_vae_priors.py $(STAGE_ARGS) --case $*
	$(call INPUTS,save)

$(SKILLS): $(SKILL_CASES)
	$(PY) 02_train_vae_priors.py $(STAGE_ARGS)
	$(call INPUTS,save)

$(DISC): 03_train_discriminator.py mprrl/learners/weights.py $(DEMOS) $(NET_CODE)
	$(PY) 03_train_discriminator.py $(STAGE_ARGS)
	$(call INPUTS,save)

# The gates (what the family and its priors must do before any RL run): measured, then the grid.
$(GATES): 03b_check_gates.py $(SKILLS) $(DISC) $(SIM_CODE) $(NET_CODE)
	$(PY) 03b_check_gates.py $(STAGE_ARGS)
	mkdir -p $(@D) && touch $@
	$(call INPUTS,save)

# One RL run per target: $* is <case>/<method>/seed<k>, so `make -j2` runs two at a time.
# The stage itself skips a run whose fingerprint (settings, models, code) is unchanged, so touching
# params.yaml for another stage does not retrain; an incomplete run resumes from its checkpoint. A run the
# run store holds with that fingerprint is skipped too: the stage writes its target from the store's copy.
RL_DEPS := 04_train_mprrl.py mprrl/learners/sac.py mprrl/learners/weights.py $(SKILLS) $(DISC) $(GATES) $(SIM_CODE) $(NET_CODE)
ifeq ($(RL_LAUNCH),case)
# RL_LAUNCH=case: one launch per case, its runs one after another in one process (the same numbers: each
# run seeds itself); a grouped target, so make runs the case's launch once for all its summary.json files.
RL_CASES := $(sort $(foreach run,$(RUNS),$(word 1,$(subst /, ,$(run)))))
define RL_CASE_RULE
$(filter $(ART)/rl/$(1)/%,$(RL_RUNS)) &: $(RL_DEPS)
	$(PY) 04_train_mprrl.py $(STAGE_ARGS) --case $(1)
endef
$(foreach case,$(RL_CASES),$(eval $(call RL_CASE_RULE,$(case))))
else
$(ART)/rl/%/summary.json: $(RL_DEPS)
	$(PY) 04_train_mprrl.py $(STAGE_ARGS) --case $(word 1,$(subst /, ,$*)) \
	  --method $(word 2,$(subst /, ,$*)) --seed $(patsubst seed%,%,$(word 3,$(subst /, ,$*)))
endif

# The peer curve (bench-only, SB3): one run per seed, $* is <case>/sb3_sac/seed<k>; `make plots` draws it.
$(ART)/peer/%/summary.json: bench/peer_sb3.py $(SIM_CODE)
	$(PY) bench/peer_sb3.py $(STAGE_ARGS) --case $(word 1,$(subst /, ,$*)) \
	  --seed $(patsubst seed%,%,$(word 3,$(subst /, ,$*)))

$(PLOTS): 05_eval_plots.py mprrl/learners/rollout.py mprrl/learners/stats.py $(RL_RUNS) $(GATES) $(wildcard $(ART)/peer/*/sb3_sac/seed*/summary.json) \
          $(SIM_CODE) $(NET_CODE)
	$(PY) 05_eval_plots.py $(STAGE_ARGS)

clean-smoke:
	rm -rf artifacts_smoke

clean:
	rm -rf artifacts artifacts_smoke
