"""Checkpoint files: tensors plus a JSON skeleton, checksummed, written atomically.

A checkpoint is one ``torch.save`` file holding only strings and tensors, so
``torch.load(..., weights_only=True)`` reads it without running code. The payload (any nest
of dicts, lists, numbers, strings, numpy arrays and tensors) is split into a JSON skeleton and
a flat name -> tensor map; a SHA-256 over both is stored beside them and checked on load. A
truncated, corrupted, foreign or mismatched file is a ``ValueError``, never a partial load.

Files are written to a temporary file in the target folder, flushed, fsynced and moved into
place with ``os.replace``, so a kill at any moment leaves either the old or the new file.
"""

import hashlib
import json
import os
import pathlib
import tempfile

import numpy as np
import torch

FORMAT = 'hrl_agent-checkpoint'
VERSION = 1
KINDS = ('hrl', 'dqn', 'hrl_table', 'dqn_table', 'replay')
_TENSOR = '__tensor__'
_NDARRAY = '__ndarray__'


def save(path, kind: str, payload: dict) -> pathlib.Path:
    """Write ``payload`` atomically to ``path``; returns the path."""
    if kind not in KINDS:
        raise ValueError(f'checkpoint kind must be one of {KINDS}, got {kind!r}')
    tensors = {}
    skeleton = json.dumps(_flatten(payload, 'p', tensors), sort_keys=True)
    record = {'format': FORMAT, 'version': str(VERSION), 'kind': kind, 'skeleton': skeleton,
              'checksum': _checksum(kind, skeleton, tensors), 'tensors': tensors}
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    descriptor, temporary = tempfile.mkstemp(prefix=path.name + '.', suffix='.tmp',
                                             dir=path.parent)
    try:
        with os.fdopen(descriptor, 'wb') as stream:
            torch.save(record, stream)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(temporary, path)
    except BaseException:
        if os.path.exists(temporary):
            os.unlink(temporary)
        raise
    _fsync_dir(path.parent)
    return path


def load(path, kind: str | None = None) -> dict:
    """Verify a checkpoint and return its payload: arrays as numpy, tensors as torch.

    :param kind: expected kind; a different one is a ValueError.
    """
    path = pathlib.Path(path)
    if not path.is_file():
        raise ValueError(f'checkpoint {path}: no such file')
    try:
        record = torch.load(path, map_location='cpu', weights_only=True)
    except Exception as error:  # truncated or corrupted archives raise many kinds
        raise ValueError(f'checkpoint {path}: unreadable ({type(error).__name__}: '
                         f'{error}); the file is truncated or corrupted') from None
    if not isinstance(record, dict) or record.get('format') != FORMAT:
        raise ValueError(f'checkpoint {path}: not an {FORMAT} file')
    if record.get('version') != str(VERSION):
        raise ValueError(f'checkpoint {path}: format version {record.get("version")!r}, this '
                         f'code reads version {VERSION}')
    stored_kind = record.get('kind')
    if kind is not None and stored_kind != kind:
        raise ValueError(f'checkpoint {path}: holds a {stored_kind!r} agent, expected {kind!r}')
    tensors = record.get('tensors')
    skeleton = record.get('skeleton')
    if not isinstance(tensors, dict) or not isinstance(skeleton, str) or not all(
            isinstance(t, torch.Tensor) for t in tensors.values()):
        raise ValueError(f'checkpoint {path}: malformed record')
    if record.get('checksum') != _checksum(stored_kind, skeleton, tensors):
        raise ValueError(f'checkpoint {path}: checksum mismatch; the file is corrupted')
    try:
        return _unflatten(json.loads(skeleton), tensors)
    except (KeyError, ValueError, TypeError) as error:
        raise ValueError(f'checkpoint {path}: malformed skeleton ({error})') from None


def require(payload: dict, *keys, where='checkpoint'):
    """Raise a ValueError naming the first missing key."""
    for key in keys:
        if key not in payload:
            raise ValueError(f'{where}: missing key {key!r}')


def _flatten(value, name, tensors):
    if isinstance(value, torch.Tensor):
        tensors[name] = value.detach().cpu().contiguous()
        return {_TENSOR: name}
    if isinstance(value, np.ndarray):
        tensors[name] = torch.from_numpy(np.ascontiguousarray(value))
        return {_NDARRAY: name}
    if isinstance(value, dict):
        for key in value:
            if not isinstance(key, (str, int)) or isinstance(key, bool):
                raise TypeError(f'{name}: checkpoint keys must be str or int, got {key!r}')
        if any(isinstance(k, int) for k in value):
            # JSON keys are strings: keep int keys (optimiser state) recoverable
            return {'__intkeys__': [[k, _flatten(v, f'{name}.{k}', tensors)]
                                    for k, v in value.items()]}
        return {k: _flatten(v, f'{name}.{k}', tensors) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_flatten(v, f'{name}.{i}', tensors) for i, v in enumerate(value)]
    if isinstance(value, (np.integer, np.floating, np.bool_)):
        return value.item()
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    raise TypeError(f'{name}: cannot store a {type(value).__name__} in a checkpoint')


def _unflatten(value, tensors):
    if isinstance(value, dict):
        if _TENSOR in value and len(value) == 1:
            return tensors[value[_TENSOR]]
        if _NDARRAY in value and len(value) == 1:
            return tensors[value[_NDARRAY]].numpy()
        if '__intkeys__' in value and len(value) == 1:
            return {k: _unflatten(v, tensors) for k, v in value['__intkeys__']}
        return {k: _unflatten(v, tensors) for k, v in value.items()}
    if isinstance(value, list):
        return [_unflatten(v, tensors) for v in value]
    return value


def _checksum(kind, skeleton: str, tensors: dict) -> str:
    digest = hashlib.sha256()
    digest.update(f'{kind}\0{skeleton}\0'.encode())
    for name in sorted(tensors):
        tensor = tensors[name]
        digest.update(f'{name}\0{tensor.dtype}\0{tuple(tensor.shape)}\0'.encode())
        digest.update(tensor.contiguous().view(-1).view(torch.uint8).numpy().data
                      if tensor.numel() else b'')
    return digest.hexdigest()


def _fsync_dir(folder):
    try:
        descriptor = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(descriptor)
    finally:
        os.close(descriptor)
