"""cps: describe, check, run and archive FSI experiments on a cyber-physical rig.

``cpsrecipe`` is the recipe language and compiler; ``cpsrecipe.runtime``
(the repository's ``runtime/`` folder) executes trial lists on a backend.
Importing either leaves the process as it was (``runtime.process.configure``).
"""

__version__ = "0.1.0"
