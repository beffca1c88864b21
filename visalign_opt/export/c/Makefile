# Builds the controller step (static and shared library) and the test-vector harness.
#   make          libvisalign_step.a, libvisalign_step.so, va_replay
#   make test     replays vectors.txt through the step (same codes, forces within 1e-9)
# The libraries hold the step and the set-up's numbers (va_default_params, visalign_params.c);
# the step alone (visalign_step.o) serves any set-up whose va_params the caller fills.
CC ?= cc
CFLAGS ?= -std=c99 -Wall -Wextra -Werror -O2
OBJ = visalign_step.o visalign_params.o

all: libvisalign_step.a libvisalign_step.so va_replay

visalign_step.o: visalign_step.c visalign_step.h visalign_config.h
	$(CC) $(CFLAGS) -fPIC -c visalign_step.c -o $@

visalign_params.o: visalign_params.c visalign_step.h visalign_config.h
	$(CC) $(CFLAGS) -fPIC -c visalign_params.c -o $@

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
