# libFuzzer harness of the generated core (host only; needs clang with its fuzzer runtime,
# on Debian clang-14 and libclang-rt-14-dev).
#   make                     build fuzz_core against the core in FW (default: the folder above)
#   make run RUNS=20000      fixed number of executions from corpus/ (seed 1); new inputs
#                            go to new/ so the checked-in corpus stays as it is
#   make FW=DIR DAC_MAX=N    another folder; DAC limits of the design (default: the header's
#                            <PREFIX>_DAC_MAX, DAC_MIN 0); PREFIX=name for a core
#                            generated with another symbol prefix (default hamr)
# A finding (sanitizer report, out-of-range DAC) stops the run with exit status != 0 and
# leaves the input as crash-<sha1> in the working directory.
FW ?= ..
CLANG ?= clang-14
RUNS ?= 20000
SAN = -fsanitize=fuzzer,address,undefined -fsanitize=signed-integer-overflow \
      -fno-sanitize-recover=all
DEFS = $(if $(DAC_MIN),-DFUZZ_DAC_MIN=$(DAC_MIN)) $(if $(DAC_MAX),-DFUZZ_DAC_MAX=$(DAC_MAX)) \
       $(if $(PREFIX),-DFUZZ_PREFIX=$(PREFIX) -DFUZZ_PREFIX_UC=$(shell echo $(PREFIX) | tr a-z A-Z) \
       -DFUZZ_HEADER='"$(PREFIX)_ctrl.h"')
CFLAGS = -std=c99 -g -O1 -Wall -Wextra -Werror $(SAN) $(DEFS)
P = $(or $(PREFIX),hamr)
CORE = $(FW)/$(P)_ctrl.c $(FW)/$(P)_tables.c

all: fuzz_core

fuzz_core: fuzz_core.c $(CORE) $(wildcard $(FW)/*.h)
	$(CLANG) $(CFLAGS) -I$(FW) -o $@ fuzz_core.c $(CORE)

run: fuzz_core
	mkdir -p new
	./fuzz_core -runs=$(RUNS) -seed=1 new corpus

clean:
	rm -rf fuzz_core new crash-* leak-* timeout-* oom-*

.PHONY: all run clean
