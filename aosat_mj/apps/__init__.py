"""What a user runs: ``run.fly`` (the one way to fly a scenario and write its outputs), the
``aosat-mj`` command line (``cli``), and the studies behind the documents: the repose test
(``repose``), the grains alone (``grain_lab``) and the fastest de-tumble the coils could give
(``detumble_limit``).
"""
