"""Start the real sim, recorder and view in one namespace, as `make run` does."""

import re

from sim_helpers import sim_args

URL = re.compile(r'open (http://\S+/)')


def start_view(launch, namespace, *extra):
    """Start dpend_view on a free port in ``namespace``; return it and its URL."""
    view = launch('view', '--ros-args', '-r', f'__ns:={namespace}', '-p', 'port:=0', *extra)
    view.wait_for_output('open http://')
    return view, URL.search(view.output()).group(1)


def start_stack(launch, namespace, csv=None, **params):
    """Start sim (with ``params``), the recorder when ``csv`` is given, and the view."""
    sim = launch('sim', *sim_args(namespace, publish_clock=False, **params))
    recorder = None
    if csv is not None:
        recorder = launch('recorder', '--ros-args', '-r', f'__ns:={namespace}',
                          '-p', f'output_path:={csv}')
    view, url = start_view(launch, namespace)
    # Once it has read the sim's parameters, the page gets them on connect.
    view.wait_for_output(f'following {namespace}/dpend_sim')
    return sim, recorder, view, url
