"""What files say, and how they are read: every configuration type as a frozen dataclass
(:mod:`~testbed.config.types`, the bottom of the import graph), strict TOML reading
(:mod:`~testbed.config.fields`) and writing (:mod:`~testbed.config.toml_writer`), where the
shipped files live (:mod:`~testbed.config.resources`), and the registries that turn a
component's name into the factory that builds it (:mod:`~testbed.config.registry`)."""
