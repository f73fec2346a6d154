"""HTTP layer: thin routes over :mod:`cem_service.store` and :mod:`cem_service.supervisor`."""
