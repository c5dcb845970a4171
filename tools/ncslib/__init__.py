"""The launcher of the networked control system emulator (tools/ncs is its entry).

  paths      the source or installed tree, the build folder, the binaries
  bootstrap  packages, configure and build when stale
  domains    the Fast DDS port formula and the per-run domain lock
  plan       the plan of a run from ncs-check
  procs      the processes of a run: start with a log, alive records, state, threads, terminate
  supervise  a run: plan, start, supervision (failures, hangs), stop, summary; the secured restart
  shm        shared-memory files: tracking and cleanup
  report     progress, the summary table, missing-record warnings, ncs-summarize
  figures    the figure scripts (plot.py, sweep_plot.py), started from here only
  sweep      ncs sweep: a scenario over a grid of overrides, on ncs-sim or the emulator, local or Dask
  live       the live view: HTTP server of the page in tools/live (ncs run --live, ncs view)
  commands   the ncs subcommands and main()

The names below are the launcher's API for scripts (tests, tools/bench/run_bench.py).
"""
from .bootstrap import bootstrap, run_or_die
from .commands import main
from .domains import DomainLock, domain_in_use, domain_of_port, lock_dir, port_base
from .paths import OUT_BASE, PYTHON, ROOT, binary, build_dir, data_path, log
from .plan import plan
from .report import print_summary, summarize, warn_incomplete_records
from .shm import clean_domain_ports, clean_shm, remove_run_shm, shm_files_of, used_shm_files
from .procs import AlivePipe, Proc, _child_setup, exit_text, process_state, signal_name, terminate
from .supervise import Interrupted, run_scenario

__all__ = ["bootstrap", "run_or_die", "main", "DomainLock", "domain_in_use", "domain_of_port", "lock_dir",
           "port_base", "OUT_BASE", "PYTHON", "ROOT", "binary", "build_dir", "data_path", "log", "plan",
           "print_summary", "summarize", "warn_incomplete_records", "clean_domain_ports", "clean_shm",
           "remove_run_shm", "shm_files_of", "used_shm_files", "AlivePipe", "Interrupted", "Proc", "_child_setup",
           "exit_text", "process_state", "run_scenario", "signal_name", "terminate"]
