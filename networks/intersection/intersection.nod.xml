<?xml version="1.0" encoding="UTF-8"?>
<!-- sncosim: signalized 4-arm intersection, centre C, arms 200 m long. -->
<nodes>
    <node id="C" x="0.0" y="0.0" type="traffic_light" tl="C"/>
    <node id="N" x="0.0" y="200.0" type="priority"/>
    <node id="E" x="200.0" y="0.0" type="priority"/>
    <node id="S" x="0.0" y="-200.0" type="priority"/>
    <node id="W" x="-200.0" y="0.0" type="priority"/>
</nodes>
