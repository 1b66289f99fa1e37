"""The job layer: commands that run deploy profiles through the launcher and wait for a result.

``runner`` starts a profile and waits for its finish message; ``collect``, ``label``,
``learning`` (reward training, relabelling, policy training) and ``evaluate`` are one job
each; ``pipeline`` chains them in a run directory and ``compare`` runs many training cells
on shared data; ``report`` writes the tables and figures; ``replay`` puts a recording back
on the bus.
"""
