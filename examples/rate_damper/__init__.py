"""An example of your own controller flown by aosat-mj: a magnetic rate damper."""
