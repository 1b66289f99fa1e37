"""``splc label-ui``: a labelling page for preference pairs in the browser (people in the loop, issue 18).

``session`` keeps a labelling session on disk (the pairs, the event log, the outputs), ``scenes``
turns a segment of the dataset into what the page draws, ``app`` is the web application and
``agreement`` measures agreement between annotators and with the SPLC criteria.
"""
