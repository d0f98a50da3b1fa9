"""Experiment grids on a Ray cluster: ``hrl_experiments --backend ray``.

Every (agent, seed) chain is one Ray task that declares the CPUs its trainer keeps busy and
runs the chain's stages in curriculum order with :func:`~hrl_agent.lab.experiments.run_chain`,
so the run folder, its result files and the report are those of the local backend. The run
folder must be on storage that the driver and every node see at the same path: the driver
writes a token and a stop flag into it (``ray_grid.json``), and a task on a node that does
not read the same token refuses to start.

A chain whose worker dies (killed, out of memory, its node lost) runs again, at most
``ATTEMPTS`` times in all, and continues the stage it was in from that stage's last
checkpoint; its finished stages are kept. Progress lines reach the driver through a small
actor and are printed as the local backend prints them; a stop of the driver (SIGINT,
SIGTERM) sets the flag, and every task saves its checkpoint and ends.

Ray is imported only when this backend runs (``pip install .[ray]``).
"""

import json
import os
import pathlib
import secrets
import socket
import threading

from hrl_agent.lab.stages import read_result, stage_dir, StageError, write_json

ATTEMPTS = 3        # runs of a chain whose worker keeps dying, the first one included
POLL_S = 0.5        # how often the driver collects progress lines
STOP_POLL_S = 1.0   # how often a task asks whether the grid was stopped
GRID_FILE = 'ray_grid.json'
RAY_MISSING = ('--backend ray needs Ray: pip install .[ray] '
               '(or pip install -r requirements-ray.txt)')


def ray_missing() -> str | None:
    """Why the Ray backend cannot run here (Ray is not installed), or None."""
    try:
        import ray  # noqa: F401
    except ImportError:
        return RAY_MISSING
    return None


def chain_cpus(config, node_cpus: int) -> int:
    """The CPUs a chain with hyperparameters ``config`` keeps busy, at most ``node_cpus``.

    Its torch threads (0: torch's default, every core; the tabular agents run on one)
    times, for the HRL with parallel updates, the master's and each sub-policy's thread.
    """
    threads = getattr(config, 'torch_threads', 1) or node_cpus
    if getattr(config, 'parallel_updates', False):
        threads *= 1 + config.num_subpolicies
    return max(1, min(threads, node_cpus))


def interrupted_stage(profile, agent: str, seed: int, out) -> str | None:
    """The chain's first stage without a result: the one its dead worker was in."""
    for name in (stage.name for stage in profile.stage_list()):
        try:
            if read_result(stage_dir(out, agent, seed, name)) is None:
                return name
        except StageError:
            return name
    return None


class GridChannel:
    """The actor that carries the tasks' progress lines to the driver."""

    def __init__(self):
        self.lines = []

    def log(self, line: str):
        """Queue a progress line for the driver."""
        self.lines.append(line)

    def take(self) -> list:
        """The lines queued since the last call."""
        lines, self.lines = self.lines, []
        return lines


def read_grid(out) -> dict:
    """The driver's ``ray_grid.json`` (its token and stop flag) as this node sees it."""
    try:
        return json.loads((pathlib.Path(out) / GRID_FILE).read_text(encoding='utf-8'))
    except (OSError, ValueError):
        return {}


def run_chain_task(run_chain, profile, agent: str, seed: int, out: str, resume: bool,
                   resume_stages, channel, token: str) -> str | None:
    """One chain on a Ray worker; its stage error, or None when it finished or stopped.

    The task never waits on Ray while it trains (a waiting task lends its CPUs to others):
    its lines go out unawaited, and it reads the stop flag from the run folder.
    """
    node = socket.gethostname()
    if read_grid(out).get('token') != token:
        return (f'node {node} does not see the run folder {out} (no {GRID_FILE} of this '
                f'run); --out must be on storage every node mounts at the same path')
    import ray
    import torch
    torch.set_num_threads(1)  # as a local worker; the trainer applies its set's threads
    sent = []

    def log(line):
        sent[:] = [channel.log.remote(line)]

    log(f'[{agent} seed{seed}] on {node}, pid {os.getpid()}')
    stop = threading.Event()
    threading.Thread(target=_watch_stop, args=(out, stop), daemon=True).start()
    try:
        run_chain(profile, agent, seed, out, resume, stop, log, resume_stages)
    except StageError as error:
        return str(error)
    finally:
        stop.set()  # the chain is over: ends the watcher
        ray.get(sent)  # its lines are with the driver's channel before it returns
    return None


def _watch_stop(out, stop):
    while not stop.wait(STOP_POLL_S):
        if read_grid(out).get('stop'):
            stop.set()


def run_grid(run_chain, jobs, profile, out, address=None, resume=False, stop_event=None,
             log=print) -> list:
    """Run the (agent, seed) ``jobs`` as Ray tasks; returns the errors (empty when all went well).

    ``run_chain`` is the local backend's chain runner, called on the workers. Unless Ray is
    already initialised, joins the cluster at ``address`` as ``ray.init`` does: ``HOST:PORT``;
    ``local``, a private Ray instance on this machine; ``auto`` or None, ``$RAY_ADDRESS``,
    else the cluster last started on this machine with ``ray start`` (None: else a private
    instance).
    """
    import ray
    started_here = not ray.is_initialized()
    if started_here:
        try:
            ray.init(address=address)
        except ConnectionError as error:
            raise ConnectionError(f'cannot join the Ray cluster at {address}: {error}') from None
    try:
        return _run_grid(ray, run_chain, jobs, profile, pathlib.Path(out).resolve(), resume,
                         stop_event, log)
    finally:
        if started_here:
            ray.shutdown()


def _run_grid(ray, run_chain, jobs, profile, out, resume, stop_event, log) -> list:
    lost_worker = (ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError,
                   ray.exceptions.OutOfMemoryError, ray.exceptions.LocalRayletDiedError)
    node_cpus = max(int(node['Resources'].get('CPU', 0)) for node in ray.nodes()
                    if node['Alive'])
    cpus = {agent: chain_cpus(profile.agent_hparams(agent), node_cpus)
            for agent in profile.agents}
    token = secrets.token_hex(16)
    write_json(out / GRID_FILE, {'token': token, 'stop': False})
    channel = ray.remote(num_cpus=0)(GridChannel).remote()
    task = ray.remote(max_retries=0)(run_chain_task)
    log(f'hrl_experiments: Ray cluster of {int(ray.cluster_resources().get("CPU", 0))} CPUs; '
        f'CPUs per chain: {", ".join(f"{agent} {n}" for agent, n in cpus.items())}')

    def submit(agent, seed, attempt, resume_stages=()):
        ref = task.options(num_cpus=cpus[agent], name=f'chain {agent} seed{seed}').remote(
            run_chain, profile, agent, seed, str(out), resume, tuple(resume_stages), channel,
            token)
        pending[ref] = agent, seed, attempt

    pending, errors, stopping = {}, [], False
    for agent, seed in jobs:
        submit(agent, seed, 1)
    while pending:
        ready, _ = ray.wait(list(pending), num_returns=len(pending), timeout=POLL_S)
        for line in ray.get(channel.take.remote()):
            log(line)
        if stop_event is not None and stop_event.is_set() and not stopping:
            stopping = True
            write_json(out / GRID_FILE, {'token': token, 'stop': True})
        for ref in ready:
            agent, seed, attempt = pending.pop(ref)
            try:
                error = ray.get(ref)
            except lost_worker as lost:
                stage = interrupted_stage(profile, agent, seed, out)
                where = f'in stage {stage}' if stage else 'after its last stage'
                if attempt < ATTEMPTS and not stopping:
                    log(f'[{agent} seed{seed}] worker lost {where} ({type(lost).__name__}); '
                        f'retrying from its last checkpoint (attempt {attempt + 1} of '
                        f'{ATTEMPTS})')
                    submit(agent, seed, attempt + 1, [stage] if stage else [])
                    continue
                error = (f'worker lost {where} ({type(lost).__name__}, attempt {attempt} of '
                         f'{ATTEMPTS}); continue with --resume')
            except ray.exceptions.RayTaskError as failed:
                error = f'the chain failed: {failed}'
            if error:
                errors.append(error)
                log(f'[{agent} seed{seed}] error: {error}')
    return errors
