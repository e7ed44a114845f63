#!/usr/bin/env python3
import os, pty, sys
# Runs argv[1:] with stdout, stderr and stdin on a pseudo-terminal; prints what it wrote.
pid, fd = pty.fork()
if pid == 0:
    os.execv(sys.argv[1], sys.argv[1:])
chunks = []
while True:
    try:
        b = os.read(fd, 65536)
    except OSError:
        break
    if not b:
        break
    chunks.append(b)
_, st = os.waitpid(pid, 0)
sys.stdout.buffer.write(b"".join(chunks))
sys.exit(os.waitstatus_to_exitcode(st))
