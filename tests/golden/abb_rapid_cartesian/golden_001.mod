MODULE golden_001
    ! cartesian
    ! ofpcomp: robtargets = TCP in the work object (mm, quaternion q1 = w first); confdata cf1,cf4,cf6 = quadrants of axes 1,4,6, cfx = arm configuration
    LOCAL CONST speeddata vofp1:=[50,500,5000,1000];
    LOCAL CONST speeddata vofp2:=[40,500,5000,1000];
    LOCAL CONST robtarget p1:=[[1200.0000,0.0000,-500.0000],[0.00061707,0.70710651,-0.70710651,-0.00061707],[0,0,1,1],[9E+09,9E+09,9E+09,9E+09,9E+09,9E+09]];
    LOCAL CONST robtarget p2:=[[1200.0000,10.0000,-500.0000],[0.00237983,0.75298507,-0.65803182,0.00139708],[0,-1,1,3],[9E+09,9E+09,9E+09,9E+09,9E+09,9E+09]];
    PROC golden_001_path()
        ConfJ\On;
        ConfL\On;
        MoveJ p1, vofp1, fine, golden_tool\WObj:=golden_wobj;
        MoveL p2, vofp2, fine, golden_tool\WObj:=golden_wobj;
    ENDPROC
ENDMODULE
