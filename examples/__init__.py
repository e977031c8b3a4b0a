"""Examples of using and extending sagin (importable as ``examples.<name>`` from the repository
root, e.g. as plugins: ``SAGIN_PLUGINS=examples.maskable_ppo``)."""
