"""The sweep engine: plans (settings, static groups, memory-sized chunks,
keys), execution (one compile per group, chunks sharded over devices), the
results store and a sweep's folder (atomic files, resume), and trained
controllers."""
