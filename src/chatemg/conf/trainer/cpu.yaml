# Where Lightning trains (generators, transformer classifier). threads: torch intra-op
# threads (null = torch's default); set it to cores / parallel jobs under a parallel launcher.
accelerator: cpu
devices: 1
strategy: auto
threads: null
