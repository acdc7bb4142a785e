import os
import sys

from .cli import main

code = main()
sys.stdout.flush()
sys.stderr.flush()
# Leave without running library destructors: the results are written, and some FMU binaries
# (pythonfmu 0.7) corrupt the heap when torn down at interpreter exit.
os._exit(code or 0)
