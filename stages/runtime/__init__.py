"""Process-level plumbing shared by the stages that fan out work (``collect``, ``evaluate``)."""
