"""``sgd drive``: localisation, path following and the safety layers of the Shared Guide Dog."""
