import os
import sys

from .apps.cli import main
from .loaded import remove_extracted

code = main()
remove_extracted()  # os._exit below skips atexit
sys.stdout.flush()
sys.stderr.flush()
# Leave without running library destructors: the results are written, and some FMU binaries
# (pythonfmu 0.7) corrupt the heap when torn down at interpreter exit.
os._exit(code or 0)
