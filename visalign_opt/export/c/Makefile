# Builds the controller step (static and shared library) and the test-vector harness.
#   make          libvisalign_step.a, libvisalign_step.so, va_replay
#   make test     replays vectors.txt through the step (same codes, forces within 1e-9)
CC ?= cc
CFLAGS ?= -std=c99 -Wall -Wextra -Werror -O2
OBJ = visalign_step.o

all: libvisalign_step.a libvisalign_step.so va_replay

visalign_step.o: visalign_step.c visalign_step.h visalign_config.h visalign_config.inc
	$(CC) $(CFLAGS) -fPIC -c visalign_step.c -o $@

libvisalign_step.a: $(OBJ)
	ar rcs $@ $(OBJ)

libvisalign_step.so: $(OBJ)
	$(CC) -shared -o $@ $(OBJ) -lm

va_replay: va_replay.c libvisalign_step.a
	$(CC) $(CFLAGS) -o $@ va_replay.c libvisalign_step.a -lm

test: va_replay
	./va_replay vectors.txt

clean:
	rm -f *.o *.a *.so va_replay

.PHONY: all test clean
