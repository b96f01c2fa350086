# morphosurf — top-level entry points.
#
#   make demo    install missing Debian packages, build, run the default job
#   make check   the same set-up, then the whole test suite (what CI runs)
#
# Other targets: build, deps, install, bench, check-sanitize (every test under
# ASan+UBSan), check-sanitize-quick (the fast ones; part of check), fuzz, docs, clean.

BUILD      ?= build
JOBS       ?= 2
CMAKE_ARGS ?= -DCMAKE_BUILD_TYPE=Release
PREFIX     ?= /usr/local

# Debian packages the build and the tests need (see README "Dependencies").
DEB_PACKAGES = build-essential cmake pkg-config libsuitesparse-dev libopenblas0-openmp libinih-dev libpng-dev gnuplot-nox libhdf5-dev hdf5-tools libopenmpi-dev openmpi-bin

.PHONY: all deps build install demo check check-sanitize check-sanitize-quick sanitize-build bench docs clean fuzz

all: build

deps:
	@missing=""; for p in $(DEB_PACKAGES); do \
	  dpkg-query -W -f='$${Status}' $$p 2>/dev/null | grep -q "install ok installed" || missing="$$missing $$p"; \
	done; \
	if [ -n "$$missing" ]; then \
	  echo "installing missing Debian packages:$$missing"; \
	  if [ "$$(id -u)" = 0 ]; then SUDO=""; else SUDO="sudo"; fi; \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $$missing; \
	fi

build: deps
	@cmake -S . -B $(BUILD) $(CMAKE_ARGS) >/dev/null
	@cmake --build $(BUILD) -j $(JOBS)

# Install the static library, include/morphosurf.h, the program, morphosurf.pc
# and the CMake package into $(PREFIX) (lib/ and include/ as GNUInstallDirs
# chooses); DESTDIR=... stages the tree for packaging.  Use from C: README.md
# "Using morphosurf from C".
install: deps
	@cmake -S . -B $(BUILD) $(CMAKE_ARGS) -DCMAKE_INSTALL_PREFIX=$(PREFIX) >/dev/null
	@cmake --build $(BUILD) -j $(JOBS)
	cmake --install $(BUILD)

demo: build
	@echo "== morphosurf demo: 12 cells on a vesicle whose volume is lowered to V_r = 0.9 at fixed"
	@echo "   area; the rigidity comes from each cell's neighbour count (all five-fold here, so it"
	@echo "   is uniform).  About 15 seconds on 2 cores (examples/coupled_n12_uniform.ini, t = 2)."
	./$(BUILD)/morphosurf run examples/coupled_n12_uniform.ini --set time.t_end=2 \
	  --set output.frame_interval=0.25 --out demo --force
	@echo
	@echo "== done. Output in demo/:"
	@echo "   demo/final.png           a picture of the cells on the final surface"
	@echo "   demo/surface.pvd         the surface over time for ParaView (H, kappa, nearest cell, ...)"
	@echo "   demo/cells.pvd           the cells on the fine mesh over time (cell id, phi, neighbours)"
	@echo "   demo/series.csv          energy, area, volume, V_r, multipliers, neighbour histogram per step"
	@echo "   demo/summary.json        the final numbers; compare energy_over_8pi with the plain"
	@echo "                            Helfrich shape: build/morphosurf shape --vr 0.9 --level 3 (1.1756)"
	@echo "   then: build/morphosurf analyze demo   (tables and figures in demo/analysis/)"

# the whole suite, then the fast tests again under AddressSanitizer and
# UndefinedBehaviorSanitizer (the long physics tests and the benchmark script's test only in check-sanitize)
check: build
	cd $(BUILD) && ctest --output-on-failure -j $(JOBS)
	@$(MAKE) --no-print-directory check-sanitize-quick

SANITIZE_SLOW = test_cells|test_flow|test_coupled|test_restart$$|test_examples|test_bench_scaling

sanitize-build: deps
	@cmake -S . -B $(BUILD)-sanitize -DCMAKE_BUILD_TYPE=Debug -DCMAKE_C_FLAGS_DEBUG="-O1 -g" \
	  -DMS_SANITIZE=ON -DMS_MPI=ON >/dev/null
	@cmake --build $(BUILD)-sanitize -j $(JOBS)

check-sanitize-quick: sanitize-build
	cd $(BUILD)-sanitize && ctest --output-on-failure -j $(JOBS) -E '$(SANITIZE_SLOW)'

check-sanitize: sanitize-build
	cd $(BUILD)-sanitize && ctest --output-on-failure -j $(JOBS)

bench: build
	./$(BUILD)/bench_surface
	./$(BUILD)/bench_coupled --quick
	bash bench/scaling.sh --quick --bin ./$(BUILD)/morphosurf

# Deep fuzz campaign with libFuzzer + ASan/UBSan (docs/robustness.md "Fuzzing").
# Needs clang and libclang-rt-14-dev (not in DEB_PACKAGES: CI runs only the
# quick fuzz_quick_* tests).  One harness after the other, one process each
# (fuzz_args with -close_fd_mask=3: the CLI prints its messages; fuzz_checkpoint
# with -timeout=60, a hang of the HDF5 reader is a finding):
#   make fuzz                        every harness for FUZZ_SECONDS (60) seconds
#   make fuzz FUZZ_RUNS=1000000      a fixed number of executions instead
#   make fuzz FUZZ_TARGETS="off ply" some harnesses only
# New inputs go to $(FUZZ_BUILD)/corpus/<name>, crashes to $(FUZZ_BUILD)/crashes/<name>/.
FUZZ_BUILD   ?= $(BUILD)-fuzz-clang
FUZZ_SECONDS ?= 60
FUZZ_RUNS    ?=
FUZZ_TARGETS ?= off ply config args vtp pvd checkpoint
FUZZ_LIMIT    = $(if $(FUZZ_RUNS),-runs=$(FUZZ_RUNS),-max_total_time=$(FUZZ_SECONDS))

fuzz:
	@command -v clang >/dev/null || { echo "make fuzz needs clang (apt-get install clang libclang-rt-14-dev)"; exit 2; }
	@cmake -S . -B $(FUZZ_BUILD) -DCMAKE_C_COMPILER=clang -DCMAKE_BUILD_TYPE=RelWithDebInfo \
	  -DMS_SANITIZE=ON -DMS_FUZZ_LIBFUZZER=ON >/dev/null
	@cmake --build $(FUZZ_BUILD) -j $(JOBS) --target $(addprefix fuzz_,$(FUZZ_TARGETS))
	@for t in $(FUZZ_TARGETS); do \
	  mkdir -p $(FUZZ_BUILD)/corpus/$$t $(FUZZ_BUILD)/crashes/$$t; \
	  echo "== fuzz_$$t $(FUZZ_LIMIT)"; \
	  quiet=; if [ $$t = args ]; then quiet=-close_fd_mask=3; fi; \
	  if [ $$t = checkpoint ]; then quiet=-timeout=60; fi; \
	  $(FUZZ_BUILD)/fuzz/fuzz_$$t $(FUZZ_LIMIT) $$quiet -print_final_stats=1 \
	    -dict=fuzz/dict/$$t.dict -artifact_prefix=$(FUZZ_BUILD)/crashes/$$t/ \
	    $(FUZZ_BUILD)/corpus/$$t fuzz/corpus/$$t >$(FUZZ_BUILD)/fuzz_$$t.log 2>&1; rc=$$?; \
	  grep -E '^#[0-9]+[[:space:]]+(INITED|DONE)|^stat::(number_of_executed_units|peak_rss)|^Done' $(FUZZ_BUILD)/fuzz_$$t.log; \
	  if [ $$rc -ne 0 ]; then tail -n 60 $(FUZZ_BUILD)/fuzz_$$t.log; \
	    echo "fuzz_$$t failed (exit $$rc): input in $(FUZZ_BUILD)/crashes/$$t/, log $(FUZZ_BUILD)/fuzz_$$t.log"; exit 1; fi; \
	done

docs: build
	./$(BUILD)/morphosurf config --markdown > docs/config.md

clean:
	rm -rf $(BUILD) $(BUILD)-sanitize
