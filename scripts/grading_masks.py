#!/usr/bin/env python3
"""Grading masks for the fixtures that have no alpha channel (fixtures/masks/NAME.png, white =
subject), used by `sld bench generate` to grade drawings. They are NOT made by sld's own
segmentation: OpenCV's GrabCut (PyPI opencv-python-headless) from hand-placed rectangles,
polygons and strokes of sure subject / sure background, a dark threshold with hand-drawn bars
for the grey eagle, and a plain threshold for the horse's silhouette. Each was checked by eye
over its image (see fixtures/IMAGES.md). Run from the repository root:
    python3 scripts/grading_masks.py          # writes fixtures/masks/*.png
"""
import cv2, numpy as np, sys
SRC = 'fixtures/'
OUT = 'fixtures/masks/'
def grabcut(name, rect, fg=(), bg=(), iters=8):
    img=cv2.imread(SRC+name+'.png', cv2.IMREAD_COLOR)
    h,w=img.shape[:2]
    m=np.zeros((h,w),np.uint8)
    m[:]=cv2.GC_BGD
    x0,y0,x1,y1=rect
    m[y0:y1,x0:x1]=cv2.GC_PR_FGD
    for (kind,shape) in [(cv2.GC_FGD,fg),(cv2.GC_BGD,bg)]:
        for s in shape:
            if s[0]=='poly':
                cv2.fillPoly(m,[np.array(s[1],np.int32)],int(kind))
            elif s[0]=='line':
                pts=s[2]
                for a,b in zip(pts[:-1],pts[1:]):
                    cv2.line(m,a,b,int(kind),s[1])
            elif s[0]=='ellipse':
                cv2.ellipse(m,s[1],s[2],0,0,360,int(kind),-1)
            elif s[0]=='notellipse':
                t=np.full_like(m,1); cv2.ellipse(t,s[1],s[2],0,0,360,0,-1); m[t==1]=kind
            elif s[0]=='circle':
                cv2.circle(m,s[1],s[2],int(kind),-1)
    bgm=np.zeros((1,65),np.float64); fgm=np.zeros((1,65),np.float64)
    cv2.grabCut(img,m,None,bgm,fgm,iters,cv2.GC_INIT_WITH_MASK)
    out=np.where((m==cv2.GC_FGD)|(m==cv2.GC_PR_FGD),255,0).astype(np.uint8)
    return img,out
def save(name,img,out):
    # keep components >= 1% of the mask, fill holes
    n,lab,st,_=cv2.connectedComponentsWithStats(out,connectivity=8)
    keep=np.zeros_like(out)
    tot=(out>0).sum()
    for i in range(1,n):
        if st[i,cv2.CC_STAT_AREA]>=0.01*tot: keep[lab==i]=255
    cv2.imwrite(OUT+name+'.png',keep)

jobs={
 'astronaut':dict(rect=(10,10,480,480),fg=[('poly',[(160,40),(200,15),(250,20),(275,60),(265,100),(160,100)]),('poly',[(120,160),(160,140),(250,145),(285,200),(270,250),(150,240),(115,200)]),('circle',(360,400),80)],bg=[('poly',[(345,228),(480,228),(480,308),(345,308)]),('poly',[(0,0),(90,0),(90,180),(60,225),(38,260),(22,300),(12,340),(8,420),(0,480)]),('poly',[(280,0),(480,0),(480,228),(330,228),(300,150)])]),
 'camera':dict(rect=(0,40,360,512),fg=[('poly',[(265,142),(322,140),(326,160),(318,178),(268,178)]),('line',4,[(282,325),(237,500)]),('line',4,[(292,335),(295,485)]),('line',4,[(307,330),(400,505)]),('line',4,[(292,215),(292,312)]),('line',3,[(300,318),(335,302)])],bg=[('circle',(40,180),9)]),
 'coffee':dict(rect=(60,10,600,400),fg=[('ellipse',(278,220),(180,145)),('line',6,[(385,240),(405,60)])],bg=[('notellipse',(278,218),(215,185))]),
 'eagle':dict(rect=(150,170,700,800)),
 'jet':dict(rect=(5,150,600,420)),
 'parrots':dict(rect=(60,140,300,420)),
 'chelsea':dict(rect=(0,0,451,300),bg=[('poly',[(400,0),(451,0),(451,300),(420,300)]),('poly',[(0,0),(40,0),(0,40)])]),
}

for k in jobs:
    img, out = grabcut(k, **jobs[k]); save(k, img, out)

def eagle():
    img=cv2.imread(SRC+'eagle.png')
    g=cv2.GaussianBlur(cv2.cvtColor(img,cv2.COLOR_BGR2GRAY),(0,0),2.0)
    t=55
    d=(g<t).astype(np.uint8)*255
    d=cv2.morphologyEx(d,cv2.MORPH_OPEN,cv2.getStructuringElement(cv2.MORPH_ELLIPSE,(5,5)))
    d=cv2.morphologyEx(d,cv2.MORPH_CLOSE,cv2.getStructuringElement(cv2.MORPH_ELLIPSE,(7,7)))
    d[0:480,438:]=0
    low=np.zeros_like(d); low[595:,:]=255
    cv2.fillPoly(low,[np.array([(288,595),(368,595),(345,695),(300,695)],np.int32)],0)
    d[low>0]=0
    cv2.ellipse(d,(347,220),(24,30),0,0,360,255,-1)
    n,lab,st,_=cv2.connectedComponentsWithStats(d,connectivity=8)
    keep=np.zeros_like(d)
    for s in [(340,400),(220,540),(450,520)]:
        l=lab[s[1],s[0]]
        if l>0: keep[lab==l]=255
    for pts in [[(195,580),(145,630),(115,675),(100,720)],[(90,730),(680,695)],[(560,565),(605,590),(640,630),(660,690)]]:
        for a,b in zip(pts[:-1],pts[1:]): cv2.line(keep,a,b,255,10)
    # fill holes
    inv=(keep==0).astype(np.uint8)
    n2,l2,s2,_=cv2.connectedComponentsWithStats(inv,connectivity=4)
    for i in range(1,n2):
        if s2[i,cv2.CC_STAT_AREA]<1500: keep[l2==i]=255
    save('eagle',img,keep)

def jet():
    img=cv2.imread(SRC+'jet.png')
    poly=np.array([(12,179),(44,196),(62,185),(125,181),(144,168),(187,162),(269,187),(294,215),(400,243),(450,182),(469,184),(475,234),(544,234),(562,240),(494,262),(494,315),(487,346),(437,346),(375,327),(312,312),(262,321),(225,327),(162,346),(144,340),(206,281),(156,256),(100,234),(62,224),(44,205),(12,182)],np.int32)
    p=np.zeros(img.shape[:2],np.uint8); cv2.fillPoly(p,[poly],255)
    k=lambda r: cv2.getStructuringElement(cv2.MORPH_ELLIPSE,(2*r+1,2*r+1))
    fg=cv2.erode(p,k(5)); pr=cv2.dilate(p,k(8))
    m=np.full(p.shape,cv2.GC_BGD,np.uint8); m[pr>0]=cv2.GC_PR_BGD; m[p>0]=cv2.GC_PR_FGD; m[fg>0]=cv2.GC_FGD
    b=np.zeros((1,65));f=np.zeros((1,65))
    cv2.grabCut(img,m,None,b,f,6,cv2.GC_INIT_WITH_MASK)
    out=np.where((m==1)|(m==3),255,0).astype(np.uint8)
    save('jet',img,out)

def parrots():
    img=cv2.imread(SRC+'parrots.png')
    polys=[[(130,135),(160,125),(195,132),(240,140),(290,147),(255,157),(200,185),(220,220),(235,255),(215,257),(190,225),(170,205),(150,210),(130,205),(115,190),(95,175),(95,165),(105,160),(120,150)],
    [(80,232),(100,250),(125,260),(135,285),(150,330),(170,355),(180,390),(165,400),(145,390),(120,360),(95,345),(70,335),(55,310),(50,285),(60,265),(70,245)]]
    p=np.zeros(img.shape[:2],np.uint8)
    for q in polys: cv2.fillPoly(p,[np.array(q,np.int32)],255)
    k=lambda r: cv2.getStructuringElement(cv2.MORPH_ELLIPSE,(2*r+1,2*r+1))
    fg=cv2.erode(p,k(7)); pr=cv2.dilate(p,k(10))
    m=np.full(p.shape,cv2.GC_BGD,np.uint8); m[pr>0]=cv2.GC_PR_BGD; m[p>0]=cv2.GC_PR_FGD; m[fg>0]=cv2.GC_FGD
    cv2.fillPoly(m,[np.array([(205,150),(250,150),(240,168),(222,180),(205,176)],np.int32)],int(cv2.GC_BGD))
    cv2.fillPoly(m,[np.array([(75,340),(95,345),(110,370),(95,372),(80,355)],np.int32)],int(cv2.GC_FGD))
    b=np.zeros((1,65));f=np.zeros((1,65))
    cv2.grabCut(img,m,None,b,f,6,cv2.GC_INIT_WITH_MASK)
    out=np.where((m==1)|(m==3),255,0).astype(np.uint8)
    out=cv2.morphologyEx(out,cv2.MORPH_OPEN,k(2))
    save('parrots',img,out)

def horse():
    img = cv2.imread(SRC + 'horse.png', cv2.IMREAD_UNCHANGED)
    a = img[..., 3:4] / 255.0
    gray = (cv2.cvtColor(img[..., :3], cv2.COLOR_BGR2GRAY) * a[..., 0] + 255 * (1 - a[..., 0]))
    save('horse', img[..., :3], np.where(gray < 128, 255, 0).astype(np.uint8))

eagle(); jet(); parrots(); horse()
