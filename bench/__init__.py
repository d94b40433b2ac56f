"""The run-time-against-error benchmark of Perspective Relief (issue 3): metrics, scenes, runner, peers."""
