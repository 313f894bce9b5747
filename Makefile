# Quick start: `make demo` runs the main job, `make test` passes the tests.
# The demo's DDS traffic stays on this machine (ROS_AUTOMATIC_DISCOVERY_RANGE) unless you set otherwise.
# Both create the virtual environment .venv on first use and reuse it after.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

DEMO_BAG := runs/demo/F2-chevron-20_bag
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST

.PHONY: demo offline-demo test benchmarks lab-tools clean

$(STAMP): setup.py setup.cfg
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet -e '.[train,test,ros]'
	$(MAKE) --no-print-directory lab-tools
	touch $(STAMP)

# The profiler benchmarks/profile_runtime.py uses (py-spy, the profile extra); not needed to run or test.
$(VENV)/.profile: $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[profile]'
	touch $@

# The network laboratory (gpg-swarm --hosts, --loss) needs iproute2's ip and nftables' nft, from the
# distribution; as root they are installed when missing, otherwise the lab tests skip and say why.
lab-tools:
	@if command -v nft >/dev/null && command -v ip >/dev/null; then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
		apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq nftables iproute2 >/dev/null \
		|| echo "lab-tools: could not install nftables / iproute2; the network laboratory tests will skip"; \
	else echo "lab-tools: nft or ip missing and not root: the network laboratory tests will skip"; fi

# The product: a 20-robot formation, one robot_agent node per robot over real DDS, lockstep with
# the simulator, a bag of every topic and the plots beside it (a rerun replaces the last one).
demo: $(STAMP)
	rm -rf $(DEMO_BAG) $(DEMO_BAG)_plots
	$(BIN)/gpg-swarm --policy policies/single_integrator --scenario scenarios/n20/F2-chevron-20.json \
		--bag $(DEMO_BAG) --lockstep --max-time 40

# Offline: the shipped policy on 100-robot formations against CAPT, no ROS.
offline-demo: $(STAMP)
	$(BIN)/gpg-demo --out runs/offline_demo

test: $(STAMP)
	$(BIN)/python -m pytest -q -n 2 --dist loadgroup tests

benchmarks: $(STAMP)
	$(BIN)/python benchmarks/training_throughput.py
	$(BIN)/python benchmarks/eval_step_time.py

clean:
	rm -rf runs build *.egg-info
