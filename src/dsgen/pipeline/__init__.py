"""A render as a pipeline: the plan (tasks, one shard each), the worker that renders a task, the
executors that run tasks (this process, worker processes, Ray) and the whole run with its
manifest. Above the effects and the renderer, below the command line."""
