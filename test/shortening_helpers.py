"""What the way shorteners were built from, recorded for a test."""

from hrl_agent.learn import trainer as trainer_module


def record_stored_models(monkeypatch) -> list:
    """Patch ``StoredModel``; each one built appends (own rows, every task's rows or None)."""
    seen = []

    class Recorded(trainer_module.StoredModel):
        def __init__(self, rows, world_rows=None):
            super().__init__(rows, world_rows)
            seen.append((len(rows['action']),
                         None if world_rows is None else len(world_rows['action'])))
    monkeypatch.setattr(trainer_module, 'StoredModel', Recorded)
    return seen
