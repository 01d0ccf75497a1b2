# Builds the generated core (hamr_ctrl.c, hamr_tables.c) with the hand-written firmware:
#   make                 host shared library for software-in-the-loop (libhamr_ctrl.so)
#   make sanitize        long random-input run under ASan/UBSan on the host
#   make replay_san      replayer of recorded SIL input streams under ASan/UBSan
#   make m3 m4           bare-metal benchmark images for QEMU mps2-an385 / mps2-an386
#   make bench           run both images under QEMU and print instructions per tick
#   make size            flash/RAM of the core (tables apart) for Cortex-M4
CC ?= gcc
ARMCC ?= arm-none-eabi-gcc
QEMU ?= qemu-system-arm
WARN = -std=c99 -Wall -Wextra -Wconversion -Wsign-conversion -Wshadow -pedantic -Werror
CFLAGS ?= -O2
CORE = hamr_ctrl.c hamr_tables.c
FW = hamr_fw.c
M3 = -mcpu=cortex-m3 -mthumb -mfloat-abi=soft
M4 = -mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard
ARMLD = -T cortex_m/link.ld --specs=rdimon.specs -lc -lrdimon
QFLAGS = -nographic -semihosting-config enable=on,target=native -icount shift=6,sleep=off

all: libhamr_ctrl.so

libhamr_ctrl.so: $(CORE) $(FW) hal_host.c hamr_ctrl.h hamr_fw.h hamr_hal.h
	$(CC) $(WARN) $(CFLAGS) -fPIC -shared -o $@ $(CORE) $(FW) hal_host.c

sanitize: $(CORE) hamr_ctrl.h test_random.c
	$(CC) $(WARN) -O1 -g -fsanitize=address,undefined -fno-sanitize-recover=all \
	    -o test_random_san $(CORE) test_random.c
	./test_random_san

replay_san: $(CORE) hamr_ctrl.h replay.c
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

hamr_ctrl_m4.o: hamr_ctrl.c hamr_ctrl.h
	$(ARMCC) $(WARN) -O2 $(M4) -c -o $@ hamr_ctrl.c
hamr_tables_m4.o: hamr_tables.c hamr_ctrl.h
	$(ARMCC) $(WARN) -O2 $(M4) -c -o $@ hamr_tables.c

size: hamr_ctrl_m4.o hamr_tables_m4.o
	arm-none-eabi-size hamr_ctrl_m4.o hamr_tables_m4.o

clean:
	rm -f libhamr_ctrl.so test_random_san replay_san *.elf *.o

.PHONY: all clean sanitize m3 m4 bench size
