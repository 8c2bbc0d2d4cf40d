"""The sweep engine: plans (settings, static groups, memory-sized chunks,
keys) and their budget (memory and time estimates, limits), execution (one
compile per group, chunks sharded over devices), the results store and a
sweep's folder (atomic files, resume, final files, merged shards, the
session around them), and trained controllers."""
