"""The live system's host side, in the order data flows through it:

binner.py      spikes of every source (host encoders, the ESP32's spindle afferents)
               -> the model's input bins, on the host clock
segmenter.py   trials (approach to release) found in the signals
decision.py    the streaming SNN: a decision and its confidence after every bin
"""
