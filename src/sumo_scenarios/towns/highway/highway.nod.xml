<nodes>
    <node id="A"  x="0"    y="0"/>
    <node id="B"  x="500"  y="0"/>
    <node id="C"  x="1200" y="0"/>
    <node id="D"  x="1900" y="0"/>
    <node id="R1" x="650"  y="-110"/>
    <node id="R2" x="1050" y="-110"/>
</nodes>
