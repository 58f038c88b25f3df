"""asapbook: the book's own code, behind its chapters and scripts.

This package is not part of the library a robot user installs (:mod:`asap`);
it holds what the chapters of the book compute and show:

* :mod:`asapbook.experiments`: the paper's scenarios (Fig. 3, Table I) and the
  chapters beyond it (the other claims, the validity maps, grasp selection,
  MuJoCo's rod validated);
* :mod:`asapbook.benchmark`: the controller benchmark (tasks, runs, results);
* :mod:`asapbook.runner`: jobs on local processes or a Dask cluster;
* :mod:`asapbook.explore`: the model behind the sliders;
* :mod:`asapbook.stats`: intervals and paired tests for rates;
* :mod:`asapbook.report`: the tables;
* :mod:`asapbook.figures`: the book's figure style and the check every figure passes.

It imports :mod:`asap`; :mod:`asap` never imports it.
"""
