# Builds the generated core (hamr_ctrl.c, hamr_tables.c) for the host: a shared library
# for software-in-the-loop. Cortex-M targets follow (issue "Fixed-point C generation").
CC ?= gcc
WARN = -std=c99 -Wall -Wextra -Wconversion -Wsign-conversion -Wshadow -pedantic -Werror
CFLAGS ?= -O2
SRC = hamr_ctrl.c hamr_tables.c

all: libhamr_ctrl.so

libhamr_ctrl.so: $(SRC) hamr_ctrl.h
	$(CC) $(WARN) $(CFLAGS) -fPIC -shared -o $@ $(SRC)

# Long random-input run under AddressSanitizer and UndefinedBehaviorSanitizer.
sanitize: $(SRC) hamr_ctrl.h test_random.c
	$(CC) $(WARN) -O1 -g -fsanitize=address,undefined -fno-sanitize-recover=all \
	    -o test_random_san $(SRC) test_random.c
	./test_random_san

clean:
	rm -f libhamr_ctrl.so test_random_san

.PHONY: all clean sanitize
