"""The built-in user profiles, as YAML data (installed as the package ``sgd.builtin_profiles``)."""
