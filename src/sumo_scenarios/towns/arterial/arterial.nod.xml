<nodes>
    <node id="W"   x="-600" y="0"/>
    <node id="J1"  x="-200" y="0"   type="traffic_light"/>
    <node id="J2"  x="200"  y="0"   type="traffic_light"/>
    <node id="J3"  x="600"  y="0"   type="traffic_light"/>
    <node id="E"   x="1000" y="0"/>
    <!-- pocket starts: eastbound (pe*) and westbound (pw*) approaches widen 60 m before the junction -->
    <node id="pe1" x="-260" y="0"/>
    <node id="pe2" x="140"  y="0"/>
    <node id="pe3" x="540"  y="0"/>
    <node id="pw1" x="-140" y="0"/>
    <node id="pw2" x="260"  y="0"/>
    <node id="pw3" x="660"  y="0"/>
    <node id="N1" x="-200" y="300"/>
    <node id="S1" x="-200" y="-300"/>
    <node id="N2" x="200"  y="300"/>
    <node id="S2" x="200"  y="-300"/>
    <node id="N3" x="600"  y="300"/>
    <node id="S3" x="600"  y="-300"/>
</nodes>
