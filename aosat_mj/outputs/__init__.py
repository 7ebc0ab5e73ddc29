"""What a run writes: records and JSON files written whole or not at all (``recording``), and the
Rerun recording (``rerun_writer``, with ``rerun_style``, ``rerun_scene`` and ``rerun_estimation``).
"""
