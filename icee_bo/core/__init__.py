"""The ask/tell core and what sits on it, one concept per module.

Layers, lowest first (a module imports only from layers below it):

* :mod:`~icee_bo.core.trials`: the trial states and the trial log.
* :mod:`~icee_bo.core.encoding`: the one :class:`~icee_bo.core.encoding.CandidateEncoder`.
* :mod:`~icee_bo.core.proposer`: the proposer interface.
* :mod:`~icee_bo.core.asktell`: the one ask/tell loop, the only owner of loop state and validation.
* :mod:`~icee_bo.core.minimize`: ``minimize`` (``run_minimize``, ``MinimizeMixin``) on that loop.
* :mod:`~icee_bo.core.registry`: settings <-> proposer (the only place that names concrete proposers).
* :mod:`~icee_bo.core.campaign_file`, :mod:`~icee_bo.core.campaign_export`: file format and export.
* :mod:`~icee_bo.core.campaign`: :class:`~icee_bo.Campaign`, the ask/tell loop with labels, files and export.

Proposers (``icee_bo.optimizer``, ``icee_bo.baselines``) import the interface and ``minimize``,
never the campaign or the registry.
"""
