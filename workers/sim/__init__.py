"""Physics on the workers: SAPIEN scenes (:mod:`.scene`) and the execution check of a plan
(:mod:`.execute`). Nothing else in :mod:`folifarm.workers` imports this package, so a worker
process (or the coordinator) never imports SAPIEN unless it runs a physics job."""
