"""Retargeting between a dataset's body model and Anny, the body the shipped networks were trained for.

``retarget_body`` fits Anny to an SMPL-X sequence (``grip.retarget.body``); ``map_hands`` maps the fingers
generated on Anny back onto the SMPL-X hands (``grip.retarget.hands``). The workflow runs them as the
``retarget_body`` and ``retarget_hands`` stages when the dataset's body model is not the weights'.
"""
