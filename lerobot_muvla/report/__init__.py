"""The results report: reads a ``python -m lerobot_muvla.reproduce`` output tree and writes
docs/RESULTS.md with its tables, target verdicts and Pillow plots.

Nothing here computes a policy number of its own: every value comes from a file the pipeline
wrote (summary.json, episodes.jsonl, the map-understanding JSON, timings.json), and a missing file
is reported as "not run".

    python -m lerobot_muvla.report OUT --results docs/RESULTS.md --images docs/images/results
"""
