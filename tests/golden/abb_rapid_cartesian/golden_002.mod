MODULE golden_002
    ! cartesian
    ! ofpcomp: robtargets = TCP in the work object (mm, quaternion q1 = w first); confdata cf1,cf4,cf6 = quadrants of axes 1,4,6, cfx = arm configuration
    LOCAL CONST speeddata vofp1:=[40.4,500,5000,1000];
    LOCAL CONST speeddata vofp2:=[60,500,5000,1000];
    LOCAL CONST robtarget p1:=[[1200.0000,20.0000,-500.0000],[0.00386710,0.79545950,-0.60598350,0.00363625],[0,-1,0,1],[9E+09,9E+09,9E+09,9E+09,9E+09,9E+09]];
    LOCAL CONST robtarget p2:=[[1200.0000,30.0000,-500.0000],[0.00505724,0.83433733,-0.55119758,0.00607203],[0,-1,0,7],[9E+09,9E+09,9E+09,9E+09,9E+09,9E+09]];
    PROC golden_002_path()
        ConfJ\On;
        ConfL\On;
        MoveJ p1, vofp1, fine, golden_tool\WObj:=golden_wobj;
        MoveL p2, vofp2, z1, golden_tool\WObj:=golden_wobj;
    ENDPROC
ENDMODULE
