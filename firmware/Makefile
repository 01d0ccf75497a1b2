# Builds the generated core (<prefix>_ctrl.c, <prefix>_tables.c, listed in core.mk) with
# the hand-written firmware:
#   make                 host shared library for software-in-the-loop (libhamr_ctrl.so)
#   make sanitize        random, rail, realistic and out-of-range (any uint16_t) input
#                        run under ASan/UBSan on the host
#   make test_command    the command/tick interleaving test (no tear of ref and enable)
#   make replay_san      replayer of recorded SIL input streams under ASan/UBSan
#   make m3 m4           bare-metal benchmark images for QEMU mps2-an385 / mps2-an386
#   make bench           run both images under QEMU and print instructions per tick
#   make size            flash/RAM of the core (tables apart) for Cortex-M4
CC ?= gcc
ARMCC ?= arm-none-eabi-gcc
QEMU ?= qemu-system-arm
WARN = -std=c99 -Wall -Wextra -Wconversion -Wsign-conversion -Wshadow -pedantic -Werror
CFLAGS ?= -O2
include core.mk
FW = hamr_fw.c
M3 = -mcpu=cortex-m3 -mthumb -mfloat-abi=soft
M4 = -mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard
ARMLD = -T cortex_m/link.ld --specs=rdimon.specs -lc -lrdimon
QFLAGS = -nographic -semihosting-config enable=on,target=native -icount shift=6,sleep=off

all: libhamr_ctrl.so

libhamr_ctrl.so: $(CORE) $(CORE_H) $(FW) hal_host.c hamr_fw.h hamr_hal.h
	$(CC) $(WARN) $(CFLAGS) -fPIC -shared -o $@ $(CORE) $(FW) hal_host.c

sanitize: $(CORE) $(CORE_H) test_random.c
	$(CC) $(WARN) -O1 -g -fsanitize=address,undefined,signed-integer-overflow \
	    -fno-sanitize-recover=all -o test_random_san $(CORE) test_random.c
	./test_random_san

test_command: $(CORE) $(CORE_H) test_command.c
	$(CC) $(WARN) -O1 -g -fsanitize=address,undefined -fno-sanitize-recover=all \
	    -o test_command_bin $(CORE) test_command.c
	./test_command_bin

replay_san: $(CORE) $(CORE_H) replay.c
	$(CC) $(WARN) -O1 -g -fsanitize=address,undefined -fno-sanitize-recover=all \
	    -o $@ $(CORE) replay.c

bench_m3.elf: $(CORE) cortex_m/bench_main.c cortex_m/startup.c
	$(ARMCC) $(WARN) -O2 $(M3) -Icortex_m -I. \
	    -o $@ $(CORE) cortex_m/bench_main.c cortex_m/startup.c $(ARMLD)

bench_m4.elf: $(CORE) cortex_m/bench_main.c cortex_m/startup.c
	$(ARMCC) $(WARN) -O2 $(M4) -Icortex_m -I. \
	    -o $@ $(CORE) cortex_m/bench_main.c cortex_m/startup.c $(ARMLD)

m3: bench_m3.elf
m4: bench_m4.elf

bench: bench_m3.elf bench_m4.elf
	@printf 'cortex-m3 '; $(QEMU) -M mps2-an385 $(QFLAGS) -kernel bench_m3.elf
	@printf 'cortex-m4 '; $(QEMU) -M mps2-an386 $(QFLAGS) -kernel bench_m4.elf

$(PREFIX)_ctrl_m4.o: $(PREFIX)_ctrl.c $(CORE_H)
	$(ARMCC) $(WARN) -O2 $(M4) -D$(PREFIX_UC)_NO_HOST_API -c -o $@ $(PREFIX)_ctrl.c
$(PREFIX)_tables_m4.o: $(PREFIX)_tables.c $(CORE_H)
	$(ARMCC) $(WARN) -O2 $(M4) -c -o $@ $(PREFIX)_tables.c

size: $(PREFIX)_ctrl_m4.o $(PREFIX)_tables_m4.o
	arm-none-eabi-size $^

clean:
	rm -f libhamr_ctrl.so test_random_san test_command_bin replay_san *.elf *.o

.PHONY: all clean sanitize test_command m3 m4 bench size
